//! What `plant describe` says of a URDF: the chain it will simulate, the joints it locked and
//! the bodies it merged, as text for a person and as JSON for a script.
//!
//! JSON keys: `robot`, `root`, `tip`, `joints[]` (`name`, `type`, `axis`, `lower`, `upper`,
//! `velocity`, `effort` where the file gives them, `damping`, `friction`, `armature`),
//! `locked[]` (`name`, `type`, `value`, `how`), `bodies[]` (`joint`, `links`, `mass_kg`),
//! `mass_kg` (the moving mass), `base_mass_kg`, `warnings[]`, `engine` (`name`, `integrator`,
//! `steps_per_ms`, `joint_limits`, `contact_geoms`, `gravity`, `notes[]`).

use dynamics::ChainSpec;
use serde::Serialize;
use std::fmt::Write;

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct JointRow {
    pub name: String,
    #[serde(rename = "type")]
    pub kind: String,
    pub axis: [f64; 3],
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lower: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub upper: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub velocity: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub effort: Option<f64>,
    pub damping: f64,
    pub friction: f64,
    pub armature: f64,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct LockedRow {
    pub name: String,
    #[serde(rename = "type")]
    pub kind: String,
    pub value: f64,
    pub how: String,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct BodyRow {
    /// The chain joint that moves it; None for the base.
    pub joint: Option<String>,
    pub links: Vec<String>,
    pub mass_kg: f64,
}

/// The description of a reduced chain.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Description {
    pub robot: String,
    pub root: String,
    pub tip: String,
    pub joints: Vec<JointRow>,
    pub locked: Vec<LockedRow>,
    pub bodies: Vec<BodyRow>,
    pub mass_kg: f64,
    pub base_mass_kg: f64,
    pub warnings: Vec<String>,
    pub engine: EngineRow,
}

/// What steps the arm.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct EngineRow {
    /// "built-in" or "MuJoCo 3.17.0".
    pub name: String,
    pub integrator: String,
    /// Integrator steps a 1 ms period (None: the built-in plant picks RK4's from stability).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub steps_per_ms: Option<u32>,
    /// Whether the joints' ranges are enforced (MuJoCo's limit constraints) or only reported.
    pub joint_limits: bool,
    pub contact_geoms: usize,
    pub gravity: [f64; 3],
    pub notes: Vec<String>,
}

impl Description {
    /// The description with what steps it: `engine`, under `gravity`.
    pub fn on(mut self, engine: &dynamics::Engine, gravity: [f64; 3]) -> Self {
        self.engine.gravity = gravity;
        #[cfg(feature = "mujoco")]
        if let dynamics::Engine::Mujoco(p) = engine {
            self.engine = EngineRow {
                name: engine.label(),
                integrator: p.integrator.into(),
                steps_per_ms: (!p.from_urdf()).then_some(p.substeps),
                joint_limits: p.limits,
                contact_geoms: p.contacts,
                gravity,
                notes: p.notes.clone(),
            };
        }
        let _ = engine;
        self
    }

    pub fn of(spec: &ChainSpec) -> Self {
        Self {
            robot: spec.name.clone(),
            root: spec.root.clone(),
            tip: spec.tip.clone(),
            joints: spec
                .joints
                .iter()
                .map(|j| JointRow {
                    name: j.name.clone(),
                    kind: j.urdf_type.clone(),
                    axis: j.axis,
                    lower: j.lower,
                    upper: j.upper,
                    velocity: j.velocity,
                    effort: j.effort,
                    damping: j.damping,
                    friction: j.friction,
                    armature: j.armature,
                })
                .collect(),
            locked: spec
                .locked
                .iter()
                .map(|l| LockedRow {
                    name: l.name.clone(),
                    kind: l.urdf_type.clone(),
                    value: l.value,
                    how: l.how.clone(),
                })
                .collect(),
            bodies: spec
                .bodies
                .iter()
                .map(|b| BodyRow {
                    joint: b.joint.clone(),
                    links: b.links.clone(),
                    mass_kg: b.mass_kg,
                })
                .collect(),
            mass_kg: spec.moving_mass(),
            base_mass_kg: spec.bodies.first().map_or(0.0, |b| b.mass_kg),
            warnings: spec.warnings.clone(),
            engine: EngineRow {
                name: "built-in".into(),
                integrator: "RK4".into(),
                steps_per_ms: None,
                joint_limits: false,
                contact_geoms: 0,
                gravity: dynamics::DEFAULT_GRAVITY,
                notes: Vec::new(),
            },
        }
    }

    /// The text `plant describe` prints.
    pub fn text(&self) -> String {
        let mut o = String::new();
        let opt = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x}"));
        let _ = writeln!(
            o,
            "robot {:?}: {} joints from {:?} to {:?}, moving mass {:.3} kg (base {:.3} kg, fixed)",
            self.robot,
            self.joints.len(),
            self.root,
            self.tip,
            self.mass_kg,
            self.base_mass_kg
        );
        let _ = writeln!(
            o,
            "\n  #  joint                     type        axis                  lower     upper  velocity    effort  damping  friction  armature"
        );
        for (i, j) in self.joints.iter().enumerate() {
            let _ = writeln!(
                o,
                "  {:<2} {:<25} {:<10} [{:>5.2} {:>5.2} {:>5.2}]  {:>8} {:>9} {:>9} {:>9} {:>8} {:>9} {:>9}",
                i + 1,
                j.name,
                j.kind,
                j.axis[0],
                j.axis[1],
                j.axis[2],
                opt(j.lower),
                opt(j.upper),
                opt(j.velocity),
                opt(j.effort),
                j.damping,
                j.friction,
                j.armature
            );
        }
        let _ = writeln!(o, "\nlocked joints (held rigid at the value)");
        if self.locked.is_empty() {
            let _ = writeln!(o, "  none");
        }
        for l in &self.locked {
            let _ = writeln!(
                o,
                "  {:<28} {:<10} at {} ({})",
                l.name, l.kind, l.value, l.how
            );
        }
        let _ = writeln!(o, "\nbodies (links merged rigidly)");
        for b in &self.bodies {
            let who = b
                .joint
                .as_deref()
                .map_or("base (fixed)".to_string(), |j| format!("moved by {j}"));
            let _ = writeln!(
                o,
                "  {:<36} {:>8.3} kg  {}",
                who,
                b.mass_kg,
                b.links.join(", ")
            );
        }
        let e = &self.engine;
        let _ = writeln!(
            o,
            "\nengine {}: {}{}, joint limits {}, {} contact geom(s), gravity [{} {} {}]",
            e.name,
            e.integrator,
            e.steps_per_ms
                .map_or(String::new(), |n| format!(" ({n} step(s) a 1 ms period)")),
            if e.joint_limits {
                "enforced"
            } else {
                "reported only"
            },
            e.contact_geoms,
            e.gravity[0],
            e.gravity[1],
            e.gravity[2]
        );
        for n in &e.notes {
            let _ = writeln!(o, "  {n}");
        }
        let _ = writeln!(o, "\nwarnings");
        if self.warnings.is_empty() {
            let _ = writeln!(o, "  none");
        }
        for w in &self.warnings {
            let _ = writeln!(o, "  {w}");
        }
        o
    }
}
