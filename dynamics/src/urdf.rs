//! A serial chain from a URDF file (parsed by the `urdf-rs` crate; SPEC §10):
//!
//! - revolute and continuous joints, in chain order from the root link (the one link that is
//!   no joint's child); limits are not the dynamics' business and are ignored;
//! - fixed joints merge their child link into the body before them (its inertia moved into
//!   that body's frame); fixed links before the first moving joint belong to the base;
//! - prismatic, floating, planar and spherical joints are refused with the joint's name, and so
//!   is a link with two child joints (a branch);
//! - a missing `<inertial>` is zero mass (the URDF default); `<dynamics damping friction>` are
//!   the joint's viscous and Coulomb friction; visuals, collisions and meshes are ignored;
//! - every number must be finite and every inertia physical, else an error names the element.

use crate::chain::{Inertial, Link, SerialChain, PAYLOAD_PARAMS};
use crate::model::{Manipulator, ParamError};
use nalgebra::{Matrix3, Rotation3, Vector3};
use std::path::Path;

/// Why a URDF cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum UrdfError {
    #[error("{path}: {why}")]
    Read { path: String, why: String },
    #[error("joint {joint:?} is {kind}: only revolute and continuous joints are supported (and fixed ones, merged)")]
    JointType { joint: String, kind: String },
    #[error("link {link:?} has {count} child joints ({joints}): only serial chains are supported, not branches")]
    Branch {
        link: String,
        count: usize,
        joints: String,
    },
    #[error("no root link: every link is some joint's child")]
    NoRoot,
    #[error("several root links ({0}): a serial chain has one")]
    SeveralRoots(String),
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
    #[error("the chain has no moving joint")]
    Empty,
    #[error("the chain has {0} moving joints; at most {1} are supported")]
    TooMany(usize, usize),
}

/// A chain read from a URDF, its joint count known only at run time.
#[derive(Debug, Clone, PartialEq)]
pub struct ChainSpec {
    pub name: String,
    pub joint_names: Vec<String>,
    pub links: Vec<Link>,
}

fn finite(what: &str, v: &[f64]) -> Result<(), UrdfError> {
    match v.iter().find(|x| !x.is_finite()) {
        Some(x) => Err(UrdfError::NonFinite {
            what: what.to_string(),
            value: *x,
        }),
        None => Ok(()),
    }
}

/// The pose (xyz, rpy) as rotation and translation; URDF rpy is fixed-axis roll, pitch, yaw.
fn pose(p: &urdf_rs::Pose, what: &str) -> Result<(Matrix3<f64>, Vector3<f64>), UrdfError> {
    finite(what, &p.xyz.0)?;
    finite(what, &p.rpy.0)?;
    let [r, pi, y] = p.rpy.0;
    let rot = *Rotation3::from_euler_angles(r, pi, y).matrix();
    Ok((rot, Vector3::from(p.xyz.0)))
}

fn inertial(l: &urdf_rs::Link) -> Result<Inertial, UrdfError> {
    let i = &l.inertial;
    let what = format!("link {:?} inertial", l.name);
    let t = &i.inertia;
    finite(
        &what,
        &[i.mass.value, t.ixx, t.ixy, t.ixz, t.iyy, t.iyz, t.izz],
    )?;
    let (rot, com) = pose(&i.origin, &what)?;
    let local = Matrix3::new(
        t.ixx, t.ixy, t.ixz, t.ixy, t.iyy, t.iyz, t.ixz, t.iyz, t.izz,
    );
    let b = Inertial {
        mass: i.mass.value,
        com,
        inertia: rot * local * rot.transpose(),
    };
    b.check(&format!("link {:?}", l.name))?;
    Ok(b)
}

impl ChainSpec {
    /// Reads and checks a URDF file.
    pub fn from_file(path: &Path) -> Result<Self, UrdfError> {
        let robot = urdf_rs::read_file(path).map_err(|e| UrdfError::Read {
            path: path.display().to_string(),
            why: e.to_string(),
        })?;
        Self::from_robot(&robot)
    }

    /// Parses URDF text.
    pub fn parse(text: &str) -> Result<Self, UrdfError> {
        let robot = urdf_rs::read_from_string(text).map_err(|e| UrdfError::Read {
            path: "<text>".into(),
            why: e.to_string(),
        })?;
        Self::from_robot(&robot)
    }

    pub fn from_robot(robot: &urdf_rs::Robot) -> Result<Self, UrdfError> {
        let link = |name: &str, joint: &str| {
            robot
                .links
                .iter()
                .find(|l| l.name == name)
                .ok_or_else(|| UrdfError::MissingLink {
                    joint: joint.to_string(),
                    link: name.to_string(),
                })
        };
        for j in &robot.joints {
            link(&j.parent.link, &j.name)?;
            link(&j.child.link, &j.name)?;
        }
        let roots: Vec<&str> = robot
            .links
            .iter()
            .filter(|l| !robot.joints.iter().any(|j| j.child.link == l.name))
            .map(|l| l.name.as_str())
            .collect();
        let root = match roots.as_slice() {
            [] => return Err(UrdfError::NoRoot),
            [r] => *r,
            many => return Err(UrdfError::SeveralRoots(many.join(", "))),
        };
        let mut spec = ChainSpec {
            name: robot.name.clone(),
            joint_names: Vec::new(),
            links: Vec::new(),
        };
        // Walk from the root. `acc` is the fixed transform from the current body's frame to the
        // frame where the next joint's origin is given (fixed joints fold into it).
        let (mut acc_rot, mut acc_pos) = (Matrix3::identity(), Vector3::zeros());
        let mut at = root.to_string();
        loop {
            let kids: Vec<&urdf_rs::Joint> = robot
                .joints
                .iter()
                .filter(|j| j.parent.link == at)
                .collect();
            let j = match kids.as_slice() {
                [] => break,
                [j] => *j,
                many => {
                    return Err(UrdfError::Branch {
                        link: at.clone(),
                        count: many.len(),
                        joints: many
                            .iter()
                            .map(|j| j.name.as_str())
                            .collect::<Vec<_>>()
                            .join(", "),
                    })
                }
            };
            let (r, p) = pose(&j.origin, &format!("joint {:?} origin", j.name))?;
            let child = link(&j.child.link, &j.name)?;
            let body = inertial(child)?;
            // Joint frame in the current body's frame.
            let (jr, jp) = (acc_rot * r, acc_rot * p + acc_pos);
            match j.joint_type {
                urdf_rs::JointType::Fixed => {
                    // Merged into the current moving body; before the first one it is still the
                    // base, whose mass does not move.
                    if let Some(last) = spec.links.last_mut() {
                        last.body = last.body.merged(&body, &jr, &jp);
                    }
                    (acc_rot, acc_pos) = (jr, jp);
                }
                urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => {
                    let a = Vector3::from(j.axis.xyz.0);
                    finite(&format!("joint {:?} axis", j.name), a.as_slice())?;
                    if a.norm() < 1e-12 {
                        return Err(UrdfError::ZeroAxis(j.name.clone()));
                    }
                    let d = j.dynamics.clone().unwrap_or_default();
                    finite(
                        &format!("joint {:?} dynamics", j.name),
                        &[d.damping, d.friction],
                    )?;
                    if d.damping < 0.0 || d.friction < 0.0 {
                        return Err(UrdfError::Physics(ParamError::OutOfRange {
                            name: format!("joint {:?} dynamics", j.name),
                            value: d.damping.min(d.friction),
                            why: "damping and friction must be >= 0".into(),
                        }));
                    }
                    spec.joint_names.push(j.name.clone());
                    spec.links.push(Link {
                        rot: jr,
                        pos: jp,
                        axis: a.normalize(),
                        body,
                        damping: d.damping,
                        friction: d.friction,
                    });
                    (acc_rot, acc_pos) = (Matrix3::identity(), Vector3::zeros());
                }
                ref other => {
                    return Err(UrdfError::JointType {
                        joint: j.name.clone(),
                        kind: format!("{other:?}").to_lowercase(),
                    })
                }
            }
            at = j.child.link.clone();
        }
        if spec.links.is_empty() {
            return Err(UrdfError::Empty);
        }
        Ok(spec)
    }

    pub fn joints(&self) -> usize {
        self.links.len()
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

/// Gravity of a URDF arm unless the scenario says otherwise (SPEC §10).
pub const DEFAULT_GRAVITY: [f64; 3] = [0.0, 0.0, -9.81];
