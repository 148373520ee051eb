//! The steps of reducing a URDF tree to a chain ([`super::ChainSpec::from_robot`]): the tree's
//! index, the checks of the locks, the path from the root to the tip, the lock values of the
//! joints off the chain, and the small geometric helpers they share.

use super::{Armature, ChainOptions, UrdfError};
use crate::chain::Inertial;
use nalgebra::{Matrix3, Rotation3, Unit, Vector3};
use std::collections::HashMap;

/// `a, b, c` of names, for errors that list what the file has.
pub(super) fn names<'a>(v: impl Iterator<Item = &'a str>) -> String {
    v.collect::<Vec<_>>().join(", ")
}

pub(super) fn finite(what: &str, v: &[f64]) -> Result<(), UrdfError> {
    match v.iter().find(|x| !x.is_finite()) {
        Some(x) => Err(UrdfError::NonFinite {
            what: what.to_string(),
            value: *x,
        }),
        None => Ok(()),
    }
}

/// A rigid transform: a point x of the child frame is `rot · x + pos` in the parent's.
#[derive(Debug, Clone, Copy)]
pub(super) struct Pose {
    pub(super) rot: Matrix3<f64>,
    pub(super) pos: Vector3<f64>,
}

impl Pose {
    pub(super) const IDENTITY: Pose = Pose {
        rot: Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
        pos: Vector3::new(0.0, 0.0, 0.0),
    };
    pub(super) fn then(&self, inner: &Pose) -> Pose {
        Pose {
            rot: self.rot * inner.rot,
            pos: self.rot * inner.pos + self.pos,
        }
    }
}

/// The pose (xyz, rpy) of an element; URDF rpy is fixed-axis roll, pitch, yaw.
pub(super) fn pose(p: &urdf_rs::Pose, what: &str) -> Result<Pose, UrdfError> {
    finite(what, &p.xyz.0)?;
    finite(what, &p.rpy.0)?;
    let [r, pi, y] = p.rpy.0;
    Ok(Pose {
        rot: *Rotation3::from_euler_angles(r, pi, y).matrix(),
        pos: Vector3::from(p.xyz.0),
    })
}

/// A link's inertial in the link's frame, with NaN refused.
pub(super) fn inertial(l: &urdf_rs::Link) -> Result<Inertial, UrdfError> {
    let i = &l.inertial;
    let what = format!("link {:?} inertial", l.name);
    let t = &i.inertia;
    finite(
        &what,
        &[i.mass.value, t.ixx, t.ixy, t.ixz, t.iyy, t.iyz, t.izz],
    )?;
    let p = pose(&i.origin, &what)?;
    let local = Matrix3::new(
        t.ixx, t.ixy, t.ixz, t.ixy, t.iyy, t.iyz, t.ixz, t.iyz, t.izz,
    );
    Ok(Inertial {
        mass: i.mass.value,
        com: p.pos,
        inertia: p.rot * local * p.rot.transpose(),
    })
}

pub(super) fn type_name(t: &urdf_rs::JointType) -> &'static str {
    use urdf_rs::JointType as T;
    match t {
        T::Revolute => "revolute",
        T::Continuous => "continuous",
        T::Prismatic => "prismatic",
        T::Fixed => "fixed",
        T::Floating => "floating",
        T::Planar => "planar",
        T::Spherical => "spherical",
    }
}

pub(super) fn is_movable(t: &urdf_rs::JointType) -> bool {
    !matches!(t, urdf_rs::JointType::Fixed)
}

/// The position range a file gives a joint: none for continuous joints, and none where lower
/// and upper are both 0 (the format's default when `<limit>` is absent).
pub(super) fn range(j: &urdf_rs::Joint) -> Option<(f64, f64)> {
    use urdf_rs::JointType as T;
    let l = &j.limit;
    match j.joint_type {
        T::Revolute | T::Prismatic if !(l.lower == 0.0 && l.upper == 0.0) => {
            Some((l.lower, l.upper))
        }
        _ => None,
    }
}

/// The motion of a joint held at `value`, in its own frame.
pub(super) fn motion(j: &urdf_rs::Joint, value: f64) -> Pose {
    use urdf_rs::JointType as T;
    let axis = Vector3::from(j.axis.xyz.0);
    if value == 0.0 || axis.norm() < 1e-12 {
        return Pose::IDENTITY;
    }
    let a = axis.normalize();
    match j.joint_type {
        T::Revolute | T::Continuous => Pose {
            rot: *Rotation3::from_axis_angle(&Unit::new_unchecked(a), value).matrix(),
            pos: Vector3::zeros(),
        },
        T::Prismatic => Pose {
            rot: Matrix3::identity(),
            pos: a * value,
        },
        _ => Pose::IDENTITY,
    }
}

/// The file's tree, indexed.
pub(super) struct Tree<'a> {
    robot: &'a urdf_rs::Robot,
    pub(super) link: HashMap<&'a str, usize>,
    /// Child joint indices per link index, in file order.
    pub(super) children: Vec<Vec<usize>>,
    /// The joint whose child a link is.
    pub(super) parent: Vec<Option<usize>>,
    pub(super) root: usize,
}

impl<'a> Tree<'a> {
    pub(super) fn new(robot: &'a urdf_rs::Robot) -> Result<Self, UrdfError> {
        let link: HashMap<&str, usize> = robot
            .links
            .iter()
            .enumerate()
            .map(|(i, l)| (l.name.as_str(), i))
            .collect();
        let mut children = vec![Vec::new(); robot.links.len()];
        let mut parent: Vec<Option<usize>> = vec![None; robot.links.len()];
        let find = |name: &str, joint: &str| {
            link.get(name)
                .copied()
                .ok_or_else(|| UrdfError::MissingLink {
                    joint: joint.to_string(),
                    link: name.to_string(),
                })
        };
        for (ji, j) in robot.joints.iter().enumerate() {
            let p = find(&j.parent.link, &j.name)?;
            let c = find(&j.child.link, &j.name)?;
            if let Some(other) = parent[c] {
                return Err(UrdfError::SeveralParents(
                    j.child.link.clone(),
                    format!("{}, {}", robot.joints[other].name, j.name),
                ));
            }
            parent[c] = Some(ji);
            children[p].push(ji);
        }
        let roots: Vec<usize> = (0..robot.links.len())
            .filter(|&i| parent[i].is_none())
            .collect();
        let root = match roots.as_slice() {
            [] => return Err(UrdfError::NoRoot),
            [r] => *r,
            many => {
                return Err(UrdfError::SeveralRoots(
                    many.iter()
                        .map(|&i| robot.links[i].name.as_str())
                        .collect::<Vec<_>>()
                        .join(", "),
                ))
            }
        };
        let t = Tree {
            robot,
            link,
            children,
            parent,
            root,
        };
        // Every link reachable from the root (a loop of joints would leave some out).
        let mut seen = vec![false; robot.links.len()];
        let mut stack = vec![root];
        while let Some(l) = stack.pop() {
            seen[l] = true;
            stack.extend(t.children[l].iter().map(|&j| t.child(j)));
        }
        if let Some(first) = seen.iter().position(|s| !s) {
            let links: Vec<&str> = (first..robot.links.len())
                .filter(|&i| !seen[i])
                .map(|i| robot.links[i].name.as_str())
                .collect();
            return Err(UrdfError::Unconnected {
                root: robot.links[root].name.clone(),
                links: links.join(", "),
            });
        }
        Ok(t)
    }

    pub(super) fn child(&self, j: usize) -> usize {
        self.link[self.robot.joints[j].child.link.as_str()]
    }

    pub(super) fn joint(&self, j: usize) -> &'a urdf_rs::Joint {
        &self.robot.joints[j]
    }
}

pub(super) fn link_body(b: &Option<Inertial>) -> Inertial {
    b.unwrap_or(Inertial::ZERO)
}

/// The locks name joints of the file, with finite values within their ranges.
pub(super) fn check_locks(robot: &urdf_rs::Robot, opts: &ChainOptions) -> Result<(), UrdfError> {
    for (name, &value) in &opts.lock {
        let Some(j) = robot.joints.iter().find(|j| &j.name == name) else {
            return Err(UrdfError::UnknownLock {
                joint: name.clone(),
                known: names(robot.joints.iter().map(|j| j.name.as_str())),
            });
        };
        let bad = |why: String| UrdfError::BadLock {
            joint: name.clone(),
            value,
            why,
        };
        if !value.is_finite() {
            return Err(bad("not a finite number".into()));
        }
        use urdf_rs::JointType as T;
        match j.joint_type {
            T::Fixed => return Err(bad("a fixed joint has no position to lock".into())),
            T::Floating | T::Planar | T::Spherical if value != 0.0 => {
                return Err(bad(format!(
                    "a {} joint can only be locked at 0 (its origin)",
                    type_name(&j.joint_type)
                )))
            }
            _ => {}
        }
        if let Some((lo, hi)) = range(j) {
            if !(lo - 1e-12..=hi + 1e-12).contains(&value) {
                return Err(bad(format!("outside the joint's range [{lo}, {hi}]")));
            }
        }
    }
    Ok(())
}

impl Tree<'_> {
    /// The path root → tip, as joint indices, and its tip link: to `opts.tip`, or by default
    /// while exactly one child subtree holds a free joint (see the module's doc).
    pub(super) fn chain_path(
        &self,
        opts: &ChainOptions,
        free: &dyn Fn(usize) -> bool,
        warnings: &mut Vec<String>,
    ) -> Result<(usize, Vec<usize>), UrdfError> {
        let tree = self;
        let robot = self.robot;
        // Which subtrees hold a free joint (children after parents in a reverse DFS order).
        let mut order = Vec::with_capacity(robot.links.len());
        let mut stack = vec![tree.root];
        while let Some(l) = stack.pop() {
            order.push(l);
            stack.extend(tree.children[l].iter().map(|&j| tree.child(j)));
        }
        let mut holds_free = vec![false; robot.links.len()];
        // The most free joints on one path down from each link.
        let mut depth = vec![0usize; robot.links.len()];
        for &l in order.iter().rev() {
            holds_free[l] = tree.children[l]
                .iter()
                .any(|&j| free(j) || holds_free[tree.child(j)]);
            depth[l] = tree.children[l]
                .iter()
                .map(|&j| usize::from(free(j)) + depth[tree.child(j)])
                .max()
                .unwrap_or(0);
        }
        // The path root → tip, as joint indices.
        Ok(match &opts.tip {
            Some(t) => {
                let Some(&tl) = tree.link.get(t.as_str()) else {
                    return Err(UrdfError::UnknownTip {
                        tip: t.clone(),
                        known: names(robot.links.iter().map(|l| l.name.as_str())),
                    });
                };
                let mut path = Vec::new();
                let mut at = tl;
                while let Some(j) = tree.parent[at] {
                    path.push(j);
                    at = tree.link[tree.joint(j).parent.link.as_str()];
                }
                path.reverse();
                (tl, path)
            }
            None => {
                let mut at = tree.root;
                let mut path = Vec::new();
                loop {
                    let live: Vec<usize> = tree.children[at]
                        .iter()
                        .copied()
                        .filter(|&j| free(j) || holds_free[tree.child(j)])
                        .collect();
                    match live.as_slice() {
                        [j] => {
                            path.push(*j);
                            at = tree.child(*j);
                        }
                        [] => break,
                        many if !path.iter().any(|&j| free(j)) => {
                            // Nothing moves yet: a base that carries several limbs (two
                            // arms, wheels and an arm, legs and an arm). Follow the limb
                            // with the most joints, the first in the file on a tie.
                            let best = *many
                                .iter()
                                .max_by_key(|&&j| {
                                    (
                                        usize::from(free(j)) + depth[tree.child(j)],
                                        std::cmp::Reverse(j),
                                    )
                                })
                                .expect("many is not empty");
                            warnings.push(format!(
                                "link {:?} branches into {} subtrees with movable joints before \
                                 any joint of the chain (through {}); the chain follows {:?}, \
                                 the one with the most joints, and the others are locked (name a \
                                 `tip` to choose)",
                                robot.links[at].name,
                                many.len(),
                                names(many.iter().map(|&j| tree.joint(j).name.as_str())),
                                tree.joint(best).name
                            ));
                            path.push(best);
                            at = tree.child(best);
                        }
                        many => {
                            warnings.push(format!(
                                "the chain ends at link {:?}: {} of its child subtrees hold movable \
                                 joints (through {}); they are locked (name a `tip` to follow one)",
                                robot.links[at].name,
                                many.len(),
                                names(many.iter().map(|&j| tree.joint(j).name.as_str()))
                            ));
                            break;
                        }
                    }
                }
                // End at the last free joint: what lies beyond it is rigid anyway.
                while let Some(&j) = path.last() {
                    if free(j) {
                        break;
                    }
                    path.pop();
                }
                let tip = path.last().map(|&j| tree.child(j)).unwrap_or(tree.root);
                (tip, path)
            }
        })
    }
}

/// The rotor inertia of each of the n chain joints.
pub(super) fn armature_of(opts: &ChainOptions, n: usize) -> Result<Vec<f64>, UrdfError> {
    let armature: Vec<f64> = match &opts.armature {
        Armature::None => vec![0.0; n],
        Armature::All(a) => vec![*a; n],
        Armature::PerJoint(v) if v.len() == n => v.clone(),
        Armature::PerJoint(v) => {
            return Err(UrdfError::Armature(format!(
                "{} values for a chain of {} joints",
                v.len(),
                n
            )))
        }
    };
    if let Some(a) = armature.iter().find(|a| !(a.is_finite() && **a >= 0.0)) {
        return Err(UrdfError::Armature(format!(
            "{a}: must be finite and >= 0 (kg·m²)"
        )));
    }
    Ok(armature)
}

/// Lock values of every movable joint that is not a chain joint: explicit, then mimic of an
/// explicit or defaulted one, then 0 clamped into the range; with how each was found.
pub(super) fn lock_values(
    robot: &urdf_rs::Robot,
    chain_index: &HashMap<usize, usize>,
    opts: &ChainOptions,
) -> HashMap<usize, (f64, &'static str)> {
    let mut lock_value: HashMap<usize, (f64, &'static str)> = HashMap::new();
    let clamp0 = |j: &urdf_rs::Joint| match range(j) {
        Some((lo, hi)) => 0.0f64.clamp(lo.min(hi), hi.max(lo)),
        None => 0.0,
    };
    for (ji, j) in robot.joints.iter().enumerate() {
        if !is_movable(&j.joint_type) || chain_index.contains_key(&ji) {
            continue;
        }
        if let Some(&v) = opts.lock.get(&j.name) {
            lock_value.insert(ji, (v, "lock"));
        }
    }
    for (ji, j) in robot.joints.iter().enumerate() {
        if !is_movable(&j.joint_type)
            || chain_index.contains_key(&ji)
            || lock_value.contains_key(&ji)
        {
            continue;
        }
        let mimic = j.mimic.as_ref().and_then(|m| {
            let mi = robot.joints.iter().position(|x| x.name == m.joint)?;
            let master = lock_value
                .get(&mi)
                .map(|v| v.0)
                .or_else(|| (!chain_index.contains_key(&mi)).then(|| clamp0(&robot.joints[mi])))?;
            let v = m.multiplier.unwrap_or(1.0) * master + m.offset.unwrap_or(0.0);
            v.is_finite().then_some(v)
        });
        match mimic {
            Some(v) => lock_value.insert(ji, (v, "mimic")),
            None => lock_value.insert(ji, (clamp0(j), "default")),
        };
    }
    lock_value
}
