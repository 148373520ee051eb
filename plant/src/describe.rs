//! What `plant describe` says of a URDF: the chain it will simulate, the joints it locked and
//! the bodies it merged, as text for a person and as JSON for a script.
//!
//! JSON keys: `robot`, `root`, `tip`, `joints[]` (`name`, `type`, `axis`, `lower`, `upper`,
//! `velocity`, `effort` where the file gives them, `damping`, `friction`, `armature`),
//! `locked[]` (`name`, `type`, `value`, `how`), `bodies[]` (`joint`, `links`, `mass_kg`),
//! `mass_kg` (the moving mass), `base_mass_kg`, `warnings[]`.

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
}

impl Description {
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
