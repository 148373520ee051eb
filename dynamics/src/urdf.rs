//! The chain to simulate, reduced from a URDF kinematic tree (parsed by the `urdf-rs` crate).
//!
//! Robot makers publish trees, not chains: frames (`base`, `tool0`, `ee_link`), flanges, sensors
//! and grippers hang off the arm. [`ChainSpec::load`] reduces any tree to one chain, as
//! Pinocchio's `buildReducedModel` does:
//!
//! - **The path.** From the root link (the one link that is no joint's child) to the tip. The
//!   default tip is found by walking from the root while exactly one child subtree holds a
//!   movable joint; the walk stops at the last movable joint, or at a link where two or more
//!   child subtrees hold movable joints (a hand with fingers). `tip = "LINK"` names another end.
//! - **The joints.** Every revolute, continuous and prismatic joint on the path is a joint of
//!   the chain, unless it is locked. Floating, planar and spherical joints on the path are
//!   refused by name.
//! - **Locked joints.** Every movable joint off the path is locked: at `lock = { joint = value }`,
//!   or by default at 0 clamped into its limits (a mimic joint follows the joint it mimics). A
//!   joint on the path may be locked too, which removes it from the chain.
//! - **Merged bodies.** Everything rigidly attached to a chain body (fixed joints, locked joints
//!   at their values) is merged into it: mass, centre of mass, and inertia by the parallel-axis
//!   rule. What is rigidly attached to the root does not move and is left out of the dynamics.
//! - **Inertias as published.** NaN anywhere is refused, naming the element. A moving link with a
//!   negative mass or an inertia that is not positive semi-definite is refused; one that breaks
//!   the triangle inequality by up to [`crate::chain::TRIANGLE_TOLERANCE`] (25 %) of its
//!   largest moment is used as given with a warning (Pinocchio and PyBullet accept such files),
//!   beyond that refused with the amount. Links fixed to the base only warn: they never move.
//! - **Actuators.** `<limit effort>` is the actuator's rating (the plant saturates at it),
//!   `<limit lower upper>` the position range (the plant reports leaving it),
//!   `<dynamics damping friction>` viscous and Coulomb friction, and `armature` (reflected rotor
//!   inertia, which URDF has no element for) comes from the scenario or the command line.
//!
//! Visuals, collisions and meshes are ignored.

use crate::chain::{Inertial, JointKind, Link, SerialChain, PAYLOAD_PARAMS};
use crate::model::{Manipulator, ParamError};
use nalgebra::Vector3;
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

mod tree;
use tree::{
    armature_of, check_locks, finite, inertial, is_movable, link_body, lock_values, motion, pose,
    range, type_name, Pose, Tree,
};

/// Why a URDF cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum UrdfError {
    #[error("{path}: {why}")]
    Read { path: String, why: String },
    #[error("joint {joint:?} on the chain is {kind}: only revolute, continuous and prismatic joints can move in the chain (lock it with `lock = {{ {joint} = 0 }}`, or end the chain before it with `tip`)")]
    JointType { joint: String, kind: String },
    #[error("no root link: every link is some joint's child")]
    NoRoot,
    #[error("several root links ({0}): a robot description has one")]
    SeveralRoots(String),
    #[error("link {0:?} is the child of several joints ({1}): not a tree")]
    SeveralParents(String, String),
    #[error("links not connected to the root {root:?} (a loop of joints?): {links}")]
    Unconnected { root: String, links: String },
    #[error("joint {joint:?} names link {link:?}, which is not in the file")]
    MissingLink { joint: String, link: String },
    #[error("{what}: non-finite value {value}")]
    NonFinite { what: String, value: f64 },
    #[error("joint {0:?}: the axis is zero")]
    ZeroAxis(String),
    #[error("{0}")]
    Physics(#[from] ParamError),
    #[error("the chain has {got} moving joints; {expected} were expected")]
    JointCount { expected: usize, got: usize },
    #[error("the chain has no moving joint{0}")]
    Empty(String),
    #[error("the chain has {0} moving joints; at most {1} are supported (lock some with `lock`, or pick a nearer `tip`)")]
    TooMany(usize, usize),
    #[error("tip {tip:?} is not a link of the file (links: {known})")]
    UnknownTip { tip: String, known: String },
    #[error("lock {joint:?}: no joint of that name in the file (joints: {known})")]
    UnknownLock { joint: String, known: String },
    #[error("lock {joint:?} = {value}: {why}")]
    BadLock {
        joint: String,
        value: f64,
        why: String,
    },
    #[error("armature: {0}")]
    Armature(String),
}

/// The reflected rotor inertia added to M's diagonal, kg·m² (kg on a prismatic joint).
#[derive(Debug, Clone, PartialEq, Default)]
pub enum Armature {
    #[default]
    None,
    /// The same on every joint of the chain.
    All(f64),
    /// One per joint of the chain, in chain order.
    PerJoint(Vec<f64>),
}

/// How to reduce a tree: which end, which joints locked where, which armature.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ChainOptions {
    /// The link the chain ends at (default: see the module doc).
    pub tip: Option<String>,
    /// Joints held at a position (rad or m).
    pub lock: BTreeMap<String, f64>,
    pub armature: Armature,
    /// Every mass, inertia, armature, damping, friction and effort rating multiplied by this
    /// (None: 1). The same arm in other units: under τ·s it moves exactly as the original
    /// under τ, which is how a scale-free controller is checked ([`scale_link`]).
    pub mass_scale: Option<f64>,
}

impl ChainOptions {
    /// Whether these are the defaults (nothing chosen).
    pub fn is_default(&self) -> bool {
        *self == ChainOptions::default()
    }
}

/// One joint of the chain, as the file gives it.
#[derive(Debug, Clone, PartialEq)]
pub struct JointInfo {
    pub name: String,
    /// "revolute", "continuous" or "prismatic".
    pub urdf_type: String,
    pub kind: JointKind,
    /// The axis in the joint's frame, unit.
    pub axis: [f64; 3],
    /// The position range, rad or m (None: continuous, or no range in the file).
    pub lower: Option<f64>,
    pub upper: Option<f64>,
    /// The velocity limit, rad/s or m/s (None: not in the file).
    pub velocity: Option<f64>,
    /// The actuator's torque (force) rating, N·m or N (None: not in the file, or 0).
    pub effort: Option<f64>,
    pub damping: f64,
    pub friction: f64,
    pub armature: f64,
    /// The link it moves.
    pub child: String,
}

/// A joint held at a position.
#[derive(Debug, Clone, PartialEq)]
pub struct LockedJoint {
    pub name: String,
    pub urdf_type: String,
    pub value: f64,
    /// How the value was chosen: "lock", "default" (0 clamped into its limits) or "mimic".
    pub how: String,
}

/// The links merged into one rigid body.
#[derive(Debug, Clone, PartialEq)]
pub struct MergedBody {
    /// The chain joint that moves it, or None for the base.
    pub joint: Option<String>,
    /// Its links, the moving one first.
    pub links: Vec<String>,
    pub mass_kg: f64,
}

/// A chain reduced from a URDF, its joint count known only at run time.
#[derive(Debug, Clone, PartialEq)]
pub struct ChainSpec {
    pub name: String,
    pub joint_names: Vec<String>,
    pub joints: Vec<JointInfo>,
    pub links: Vec<Link>,
    pub locked: Vec<LockedJoint>,
    /// The base (what does not move) first, then one body per chain joint.
    pub bodies: Vec<MergedBody>,
    pub root: String,
    pub tip: String,
    pub warnings: Vec<String>,
}

impl ChainSpec {
    /// Reads a URDF file and reduces it with the defaults.
    pub fn from_file(path: &Path) -> Result<Self, UrdfError> {
        Self::load(path, &ChainOptions::default())
    }

    /// Reads a URDF file and reduces it as `opts` say.
    pub fn load(path: &Path, opts: &ChainOptions) -> Result<Self, UrdfError> {
        let robot = urdf_rs::read_file(path).map_err(|e| UrdfError::Read {
            path: path.display().to_string(),
            why: e.to_string(),
        })?;
        Self::from_robot(&robot, opts)
    }

    /// Parses URDF text, reduced with the defaults.
    pub fn parse(text: &str) -> Result<Self, UrdfError> {
        Self::parse_with(text, &ChainOptions::default())
    }

    /// Parses URDF text, reduced as `opts` say.
    pub fn parse_with(text: &str, opts: &ChainOptions) -> Result<Self, UrdfError> {
        let robot = urdf_rs::read_from_string(text).map_err(|e| UrdfError::Read {
            path: "<text>".into(),
            why: e.to_string(),
        })?;
        Self::from_robot(&robot, opts)
    }

    /// The chain of a parsed URDF, reduced as `opts` say: its chain joints picked and checked,
    /// the tree walked into one rigid body per chain joint, and what it reports of the file.
    pub fn from_robot(robot: &urdf_rs::Robot, opts: &ChainOptions) -> Result<Self, UrdfError> {
        let tree = Tree::new(robot)?;
        check_locks(robot, opts)?;
        let mut warnings = Vec::new();
        let (tip, chain_joints) = pick_chain(robot, &tree, opts, &mut warnings)?;
        let armature = armature_of(opts, chain_joints.len())?;
        let chain_index: HashMap<usize, usize> = chain_joints
            .iter()
            .enumerate()
            .map(|(i, &j)| (j, i))
            .collect();
        let lock_value = lock_values(robot, &chain_index, opts);
        let walked = walk(
            robot,
            &tree,
            &chain_index,
            &lock_value,
            &armature,
            &mut warnings,
        )?;
        let Walked {
            links,
            bodies,
            base,
            mut body_links,
        } = walked;
        // A chain joint's parent body is the body before it: the walk gives every chain link
        // its pose in the frame of the body carrying its parent link, which is chain body i − 1
        // (or the base for the first) because the path runs through them in order.
        let n = chain_joints.len();
        let mut out_links = Vec::with_capacity(n);
        let mut joints = Vec::with_capacity(n);
        for (i, &j) in chain_joints.iter().enumerate() {
            let mut link = links[i].expect("every chain joint is on the walk");
            link.body = bodies[i].unwrap_or(Inertial::ZERO);
            out_links.push(link);
            let jt = tree.joint(j);
            if link.effort.is_infinite() {
                warnings.push(format!(
                    "joint {:?}: no effort limit in the file; its torque is not saturated",
                    jt.name
                ));
            }
            joints.push(joint_info(jt, &link, &robot.links[tree.child(j)].name));
        }
        let mut locked: Vec<LockedJoint> = lock_value
            .iter()
            .map(|(&j, &(value, how))| LockedJoint {
                name: tree.joint(j).name.clone(),
                urdf_type: type_name(&tree.joint(j).joint_type).into(),
                value,
                how: how.into(),
            })
            .collect();
        locked.sort_by_key(|l| robot.joints.iter().position(|j| j.name == l.name));
        let mut merged = vec![MergedBody {
            joint: None,
            links: std::mem::take(&mut body_links[0]),
            mass_kg: base.mass,
        }];
        for i in 0..n {
            let mut ls = std::mem::take(&mut body_links[i + 1]);
            let first = joints[i].child.clone();
            ls.retain(|l| *l != first);
            ls.insert(0, first);
            merged.push(MergedBody {
                joint: Some(joints[i].name.clone()),
                links: ls,
                mass_kg: link_body(&bodies[i]).mass,
            });
        }
        for (i, b) in bodies.iter().enumerate() {
            link_body(b).check(&format!("the body moved by joint {:?}", joints[i].name))?;
        }
        Ok(ChainSpec {
            name: robot.name.clone(),
            joint_names: joints.iter().map(|j| j.name.clone()).collect(),
            joints,
            links: out_links,
            locked,
            bodies: merged,
            root: robot.links[tree.root].name.clone(),
            tip: robot.links[tip].name.clone(),
            warnings,
        })
    }

    pub fn joints(&self) -> usize {
        self.links.len()
    }

    /// Multiplies every mass-like quantity by `s` ([`scale_link`]), in the chain and in what it
    /// reports of the file (joint damping, friction, armature, effort; body masses).
    pub fn scale_masses(&mut self, s: f64) {
        for l in self.links.iter_mut() {
            scale_link(l, s);
        }
        for j in self.joints.iter_mut() {
            j.damping *= s;
            j.friction *= s;
            j.armature *= s;
            j.effort = j.effort.map(|e| e * s);
        }
        for b in self.bodies.iter_mut() {
            b.mass_kg *= s;
        }
    }

    /// The mass that moves (every chain body), kg.
    pub fn moving_mass(&self) -> f64 {
        self.bodies.iter().skip(1).map(|b| b.mass_kg).sum()
    }

    /// The chain with N joints, gravity `g` (base frame), no payload; checked as a whole.
    pub fn build<const N: usize>(&self, g: [f64; 3]) -> Result<SerialChain<N>, UrdfError> {
        if self.links.len() != N {
            return Err(UrdfError::JointCount {
                expected: N,
                got: self.links.len(),
            });
        }
        finite("gravity", &g)?;
        let chain = SerialChain {
            links: std::array::from_fn(|i| self.links[i]),
            gravity: Vector3::from(g),
            payload: [0.0; PAYLOAD_PARAMS.len()],
        };
        chain.validate()?;
        Ok(chain)
    }
}

/// `link` with every mass-like quantity multiplied by `s` (`mass_scale`): the body's mass and
/// inertia, the armature, damping, friction and effort rating. The joint's geometry and range
/// are lengths and angles, and stay.
pub fn scale_link(link: &mut Link, s: f64) {
    link.body.mass *= s;
    link.body.inertia *= s;
    link.armature *= s;
    link.damping *= s;
    link.friction *= s;
    link.effort *= s;
}

/// A gravity vector's check (every component finite).
pub fn finite_gravity(g: &[f64; 3]) -> Result<(), UrdfError> {
    finite("gravity", g)
}

/// Gravity of a URDF arm unless the scenario says otherwise: 9.81 m/s² along −z of the root.
pub const DEFAULT_GRAVITY: [f64; 3] = [0.0, 0.0, -9.81];

/// Generated trees for tests and benchmarks.
pub mod testing {
    use std::fmt::Write;

    fn link(o: &mut String, name: &str, mass: f64) {
        let i = 0.01 * mass;
        let _ = writeln!(
            o,
            r#"<link name="{name}"><inertial><origin xyz="0.02 0 0.05"/><mass value="{mass}"/><inertia ixx="{i}" ixy="0" ixz="0" iyy="{i}" iyz="0" izz="{i}"/></inertial></link>"#
        );
    }

    fn joint(
        o: &mut String,
        name: &str,
        kind: &str,
        parent: &str,
        child: &str,
        xyz: &str,
        axis: &str,
    ) {
        let _ = writeln!(
            o,
            r#"<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/><origin xyz="{xyz}" rpy="0 0 0"/><axis xyz="{axis}"/><limit lower="-2" upper="2" effort="50" velocity="2"/></joint>"#
        );
    }

    /// A 30-joint tree: a camera mast of 3 joints on the base, a 7-joint arm, a palm with five
    /// fingers of 4 joints each. Its default chain is the arm's 7 joints (the palm branches into
    /// five moving subtrees; the mast has fewer joints than the arm), 23 joints locked.
    pub fn tree30() -> String {
        let mut o = String::from("<robot name=\"tree30\">\n");
        link(&mut o, "base", 5.0);
        let mut parent = "base".to_string();
        for i in 1..=3 {
            let c = format!("mast{i}");
            link(&mut o, &c, 0.3);
            joint(
                &mut o,
                &format!("mast_j{i}"),
                "revolute",
                &parent,
                &c,
                "0 0.2 0.1",
                "0 0 1",
            );
            parent = c;
        }
        parent = "base".into();
        for i in 1..=7 {
            let c = format!("arm{i}");
            link(&mut o, &c, 2.0);
            let axis = if i % 2 == 0 { "0 1 0" } else { "0 0 1" };
            joint(
                &mut o,
                &format!("arm_j{i}"),
                "revolute",
                &parent,
                &c,
                "0 0 0.2",
                axis,
            );
            parent = c;
        }
        link(&mut o, "palm", 0.5);
        joint(
            &mut o,
            "wrist_flange",
            "fixed",
            &parent,
            "palm",
            "0 0 0.1",
            "1 0 0",
        );
        for f in 1..=5 {
            let mut p = "palm".to_string();
            for s in 1..=4 {
                let c = format!("finger{f}_{s}");
                link(&mut o, &c, 0.02);
                joint(
                    &mut o,
                    &format!("finger{f}_j{s}"),
                    "revolute",
                    &p,
                    &c,
                    "0.01 0 0.03",
                    "1 0 0",
                );
                p = c;
            }
        }
        o.push_str("</robot>\n");
        o
    }
}

/// The chain's tip link and its free joints (movable, not locked) from the root to the tip, in
/// order: each revolute, continuous or prismatic, at least one, at most
/// [`protocol::MAX_JOINTS`]. A free joint that mimics another is warned of (it moves on its own).
fn pick_chain(
    robot: &urdf_rs::Robot,
    tree: &Tree<'_>,
    opts: &ChainOptions,
    warnings: &mut Vec<String>,
) -> Result<(usize, Vec<usize>), UrdfError> {
    let free = |j: usize| {
        let jt = tree.joint(j);
        is_movable(&jt.joint_type) && !opts.lock.contains_key(&jt.name)
    };
    let (tip, path) = tree.chain_path(opts, &free, warnings)?;
    let chain_joints: Vec<usize> = path.iter().copied().filter(|&j| free(j)).collect();
    for &j in &chain_joints {
        let jt = tree.joint(j);
        use urdf_rs::JointType as T;
        if !matches!(jt.joint_type, T::Revolute | T::Continuous | T::Prismatic) {
            return Err(UrdfError::JointType {
                joint: jt.name.clone(),
                kind: type_name(&jt.joint_type).into(),
            });
        }
    }
    if chain_joints.is_empty() {
        let why = match &opts.tip {
            Some(t) => format!(
                " between the root {:?} and the tip {t:?}",
                robot.links[tree.root].name
            ),
            None => format!(" from the root {:?}", robot.links[tree.root].name),
        };
        return Err(UrdfError::Empty(why));
    }
    if chain_joints.len() > protocol::MAX_JOINTS {
        return Err(UrdfError::TooMany(chain_joints.len(), protocol::MAX_JOINTS));
    }
    for &j in &chain_joints {
        if tree.joint(j).mimic.is_some() {
            warnings.push(format!(
                "joint {:?} mimics another in the file; in the chain it moves on its own",
                tree.joint(j).name
            ));
        }
    }
    Ok((tip, chain_joints))
}

/// The tree walked from the root, each link merged into the body that carries it.
struct Walked {
    /// Chain joint i's link, its pose in the frame of the body before it (no body yet).
    links: Vec<Option<Link>>,
    /// Body i's inertial: None until the body's own link is seen, so that its inertial is taken
    /// as is, not merged into zero (which would round its centre of mass by an ulp and change
    /// every figure after).
    bodies: Vec<Option<Inertial>>,
    /// What is fixed to the base.
    base: Inertial,
    /// The links of the base (0) and of each body (i + 1), in walk order.
    body_links: Vec<Vec<String>>,
}

/// Walks the tree: each link's pose in the frame of the body that carries it, merging its
/// inertial into that body (None: the base); a locked joint moves its child by its lock value.
fn walk(
    robot: &urdf_rs::Robot,
    tree: &Tree<'_>,
    chain_index: &HashMap<usize, usize>,
    lock_value: &HashMap<usize, (f64, &'static str)>,
    armature: &[f64],
    warnings: &mut Vec<String>,
) -> Result<Walked, UrdfError> {
    let n = chain_index.len();
    let mut w = Walked {
        links: vec![None; n],
        bodies: vec![None; n],
        base: Inertial::ZERO,
        body_links: vec![Vec::new(); n + 1],
    };
    let mut stack: Vec<(usize, Option<usize>, Pose)> = vec![(tree.root, None, Pose::IDENTITY)];
    while let Some((l, body, at)) = stack.pop() {
        let link = &robot.links[l];
        let b = inertial(link)?;
        match body {
            Some(i) => {
                let what = format!("link {:?}", link.name);
                b.check(&what)?;
                let tri = b.triangle_violation();
                if tri > 1e-9 {
                    warnings.push(format!(
                        "link {:?}: its principal moments break the triangle inequality by \
                         {:.2} % of the largest; used as given",
                        link.name,
                        100.0 * tri
                    ));
                }
                w.bodies[i] = Some(match w.bodies[i] {
                    None => b,
                    Some(body) => body.merged(&b, &at.rot, &at.pos),
                });
            }
            None => {
                if let Err(e) = b.check(&format!("link {:?}", link.name)) {
                    warnings.push(format!("{e} (fixed to the base: it never moves)"));
                } else {
                    w.base = w.base.merged(&b, &at.rot, &at.pos);
                }
            }
        }
        w.body_links[body.map_or(0, |i| i + 1)].push(link.name.clone());
        for &j in tree.children[l].iter().rev() {
            let jt = tree.joint(j);
            let origin = pose(&jt.origin, &format!("joint {:?} origin", jt.name))?;
            let c = tree.child(j);
            if let Some(&i) = chain_index.get(&j) {
                w.links[i] = Some(chain_link(jt, &at.then(&origin), armature[i])?);
                stack.push((c, Some(i), Pose::IDENTITY));
            } else {
                let v = lock_value.get(&j).map_or(0.0, |v| v.0);
                stack.push((c, body, at.then(&origin).then(&motion(jt, v))));
            }
        }
    }
    Ok(w)
}

/// Chain joint `jt`'s link at `frame` (no body yet): its axis (finite, non-zero), damping and
/// friction (finite, ≥ 0), armature, effort (∞ where the file gives none) and range.
fn chain_link(jt: &urdf_rs::Joint, frame: &Pose, armature: f64) -> Result<Link, UrdfError> {
    let axis = Vector3::from(jt.axis.xyz.0);
    finite(&format!("joint {:?} axis", jt.name), axis.as_slice())?;
    if axis.norm() < 1e-12 {
        return Err(UrdfError::ZeroAxis(jt.name.clone()));
    }
    let d = jt.dynamics.clone().unwrap_or_default();
    finite(
        &format!("joint {:?} dynamics", jt.name),
        &[d.damping, d.friction],
    )?;
    if d.damping < 0.0 || d.friction < 0.0 {
        return Err(UrdfError::Physics(ParamError::OutOfRange {
            name: format!("joint {:?} dynamics", jt.name),
            value: d.damping.min(d.friction),
            why: "damping and friction must be >= 0".into(),
        }));
    }
    Ok(Link {
        kind: match jt.joint_type {
            urdf_rs::JointType::Prismatic => JointKind::Prismatic,
            _ => JointKind::Revolute,
        },
        rot: frame.rot,
        pos: frame.pos,
        axis: axis.normalize(),
        body: Inertial::ZERO,
        damping: d.damping,
        friction: d.friction,
        armature,
        effort: match jt.limit.effort {
            e if e.is_finite() && e > 0.0 => e,
            _ => f64::INFINITY,
        },
        lower: range(jt).map_or(f64::NEG_INFINITY, |r| r.0),
        upper: range(jt).map_or(f64::INFINITY, |r| r.1),
    })
}

/// What the chain reports of joint `jt` as the file gave it, with `link`'s limits (None where
/// the file gives none) and the name of its child link.
fn joint_info(jt: &urdf_rs::Joint, link: &Link, child: &str) -> JointInfo {
    let given = |v: f64| v.is_finite().then_some(v);
    let velocity = jt.limit.velocity;
    JointInfo {
        name: jt.name.clone(),
        urdf_type: type_name(&jt.joint_type).into(),
        kind: link.kind,
        axis: [link.axis[0], link.axis[1], link.axis[2]],
        lower: given(link.lower),
        upper: given(link.upper),
        velocity: (velocity.is_finite() && velocity > 0.0).then_some(velocity),
        effort: given(link.effort),
        damping: link.damping,
        friction: link.friction,
        armature: link.armature,
        child: child.to_string(),
    }
}
