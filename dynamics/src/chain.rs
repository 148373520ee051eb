//! Serial chains of revolute and prismatic joints (Featherstone, *Rigid Body Dynamics
//! Algorithms*, ch. 5–6):
//! τ = M(q) q̈ + N(q, q̇), N = C(q, q̇) q̇ + g(q) + τf(q̇).
//!
//! - [`SerialChain::rnea`]: recursive Newton–Euler inverse dynamics, O(n): velocities and
//!   accelerations outward from the fixed base, forces inward. Gravity enters as a base
//!   acceleration of −g, so `rnea(q, q̇, 0)` is exactly N without friction.
//! - [`SerialChain::crba`]: composite-rigid-body M(q), O(n²): each subtree's inertia accumulated
//!   inward, then the force needed to spin it about joint i, carried to every ancestor j, gives
//!   M_ji.
//! - Forward dynamics q̈ = M⁻¹(τ − N) by a Cholesky solve ([`Manipulator::forward`]).
//!
//! Everything is 3-vector algebra in each body's frame (frame i = joint i's frame turned by q_i
//! about its axis, or slid by q_i along it for a prismatic joint), with fixed-size nalgebra types: no allocation per call. The model is read from
//! a URDF by [`crate::urdf`]. A payload (mass, centre of mass and inertia of a body rigidly fixed
//! to the last link, zero by default) is hot-swappable as `payload.*` parameters.

use crate::model::{sign0, Manipulator, Matrix, ParamError, Vector};
use nalgebra::{Matrix3, Rotation3, Unit, Vector3};

/// Mass properties of one rigid body in its own frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inertial {
    pub mass: f64,
    /// Centre of mass.
    pub com: Vector3<f64>,
    /// Rotational inertia about the centre of mass, in the body's frame.
    pub inertia: Matrix3<f64>,
}

impl Inertial {
    pub const ZERO: Inertial = Inertial {
        mass: 0.0,
        com: Vector3::new(0.0, 0.0, 0.0),
        inertia: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };

    /// Inertia about the frame origin (parallel axis).
    pub fn about_origin(&self) -> Matrix3<f64> {
        let c = self.com;
        self.inertia + (Matrix3::identity() * c.dot(&c) - c * c.transpose()) * self.mass
    }

    /// This body and `other` (given in the frame reached by rotation `r` and offset `p`: a
    /// point x of `other` is r·x + p here) as one body in this frame.
    pub fn merged(&self, other: &Inertial, r: &Matrix3<f64>, p: &Vector3<f64>) -> Inertial {
        let m = self.mass + other.mass;
        if m <= 0.0 {
            return Inertial::ZERO;
        }
        let c_other = r * other.com + p;
        let com = (self.com * self.mass + c_other * other.mass) / m;
        let shift = |mass: f64, d: Vector3<f64>| {
            (Matrix3::identity() * d.dot(&d) - d * d.transpose()) * mass
        };
        let inertia = self.inertia
            + shift(self.mass, self.com - com)
            + r * other.inertia * r.transpose()
            + shift(other.mass, c_other - com);
        Inertial {
            mass: m,
            com,
            inertia,
        }
    }

    /// How far the principal moments break the triangle inequality (each at most the sum of
    /// the other two), as a fraction of the largest moment; 0 when they keep it. Published
    /// descriptions often break it by a fraction of a percent (rounded or CAD-estimated
    /// values), which Pinocchio and PyBullet accept as given.
    pub fn triangle_violation(&self) -> f64 {
        let e = self.inertia.symmetric_eigenvalues();
        let top = e.max();
        if !(top > 0.0) {
            return 0.0;
        }
        let over = (0..3)
            .map(|i| e[i] - e[(i + 1) % 3] - e[(i + 2) % 3])
            .fold(0.0f64, f64::max);
        over / top
    }

    /// Physical consistency: mass ≥ 0, the inertia symmetric positive semi-definite, and its
    /// principal moments within [`TRIANGLE_TOLERANCE`] of the triangle inequality.
    pub fn check(&self, what: &str) -> Result<(), ParamError> {
        let all = std::iter::once(self.mass)
            .chain(self.com.iter().copied())
            .chain(self.inertia.iter().copied());
        if let Some(v) = all.clone().find(|v| !v.is_finite()) {
            return Err(ParamError::NonFinite {
                name: what.to_string(),
                value: v,
            });
        }
        if self.mass < 0.0 {
            return Err(ParamError::OutOfRange {
                name: format!("{what} mass"),
                value: self.mass,
                why: "a mass must be >= 0".into(),
            });
        }
        let asym = (self.inertia - self.inertia.transpose()).abs().max();
        let e = self.inertia.symmetric_eigenvalues();
        let tol = 1e-9 * (1.0 + self.inertia.abs().max());
        if asym > tol || e.min() < -tol {
            return Err(ParamError::OutOfRange {
                name: format!("{what} inertia"),
                value: e.min(),
                why: format!(
                    "not positive semi-definite (principal moments {:.6e}, {:.6e}, {:.6e})",
                    e[0], e[1], e[2]
                ),
            });
        }
        let tri = self.triangle_violation();
        if tri > TRIANGLE_TOLERANCE {
            return Err(ParamError::OutOfRange {
                name: format!("{what} inertia"),
                value: e.max(),
                why: format!(
                    "not a physical inertia: the largest principal moment exceeds the sum of the \
                     other two by {:.1} % of itself (moments {:.6e}, {:.6e}, {:.6e}; the triangle \
                     inequality is accepted up to {:.0} %)",
                    100.0 * tri,
                    e[0],
                    e[1],
                    e[2],
                    100.0 * TRIANGLE_TOLERANCE
                ),
            });
        }
        Ok(())
    }
}

/// The largest triangle-inequality violation of an inertia that is used as given (with a
/// warning), as a fraction of its largest principal moment; beyond it the inertia is refused.
/// Published descriptions break it: PyBullet's xArm6 by 13.5 % (link3), others by a fraction
/// of a percent. The simulation only needs a positive semi-definite inertia (M(q) stays
/// positive definite); the inequality tells a physical mass distribution, which a CAD export
/// or a rounding can miss by that much. Beyond a quarter the numbers are not a body's.
pub const TRIANGLE_TOLERANCE: f64 = 0.25;

/// How a joint moves its body: about its axis (revolute, continuous) or along it (prismatic).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    Revolute,
    Prismatic,
}

/// One moving body and the joint that moves it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Link {
    pub kind: JointKind,
    /// Rotation from joint frame to parent body frame at q = 0 (the joint origin's rpy, with any
    /// fixed joints before it folded in).
    pub rot: Matrix3<f64>,
    /// Joint origin in the parent body's frame.
    pub pos: Vector3<f64>,
    /// Joint axis, unit, in the joint frame.
    pub axis: Vector3<f64>,
    pub body: Inertial,
    /// Viscous friction, N·m·s/rad (URDF `damping`).
    pub damping: f64,
    /// Coulomb friction, N·m (URDF `friction`).
    pub friction: f64,
    /// Reflected rotor inertia (kg·m², or kg for a prismatic joint), added to M's diagonal:
    /// the motor spins `gear ratio` times faster than the joint, so its inertia appears at the
    /// joint multiplied by the ratio squared, with no coupling to the other joints.
    pub armature: f64,
    /// The actuator's rating, N·m or N (URDF `<limit effort>`; ∞ where the file gives none).
    pub effort: f64,
    /// The position range (URDF `<limit lower upper>`; ±∞ where the file gives none).
    pub lower: f64,
    pub upper: f64,
}

/// The payload's parameters (a body rigidly fixed to the last link's frame): the first ten of
/// [`CHAIN_PARAMS`].
pub const PAYLOAD_PARAMS: [&str; 10] = {
    let mut p = [""; 10];
    let mut i = 0;
    while i < 10 {
        p[i] = CHAIN_PARAMS[i];
        i += 1;
    }
    p
};

/// Every hot-swappable parameter of a chain of up to 8 joints: the payload, then each joint's
/// viscous damping (N·m·s/rad), dry friction (N·m) and armature (kg·m²), `joint<j>.damping`,
/// `joint<j>.friction`, `joint<j>.armature` (j from 1). A chain of N joints has the first
/// 10 + 3 N.
pub const CHAIN_PARAMS: [&str; 10 + 3 * 8] = [
    "payload.mass",
    "payload.com_x",
    "payload.com_y",
    "payload.com_z",
    "payload.ixx",
    "payload.iyy",
    "payload.izz",
    "payload.ixy",
    "payload.ixz",
    "payload.iyz",
    "joint1.damping",
    "joint1.friction",
    "joint1.armature",
    "joint2.damping",
    "joint2.friction",
    "joint2.armature",
    "joint3.damping",
    "joint3.friction",
    "joint3.armature",
    "joint4.damping",
    "joint4.friction",
    "joint4.armature",
    "joint5.damping",
    "joint5.friction",
    "joint5.armature",
    "joint6.damping",
    "joint6.friction",
    "joint6.armature",
    "joint7.damping",
    "joint7.friction",
    "joint7.armature",
    "joint8.damping",
    "joint8.friction",
    "joint8.armature",
];

/// An N-joint serial chain on a fixed base.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SerialChain<const N: usize> {
    pub links: [Link; N],
    /// Gravity in the base frame, m/s² (URDF convention: 9.81 along −z).
    pub gravity: Vector3<f64>,
    /// Payload on the last link: [mass, com x y z, ixx iyy izz ixy ixz iyz] (about its COM).
    pub payload: [f64; 10],
}

fn payload_inertial(p: &[f64; 10]) -> Inertial {
    Inertial {
        mass: p[0],
        com: Vector3::new(p[1], p[2], p[3]),
        inertia: Matrix3::new(p[4], p[7], p[8], p[7], p[5], p[9], p[8], p[9], p[6]),
    }
}

impl<const N: usize> SerialChain<N> {
    /// The body of link i including the payload on the last one.
    fn body(&self, i: usize) -> Inertial {
        let b = self.links[i].body;
        if i + 1 == N && self.payload[0] != 0.0 {
            b.merged(
                &payload_inertial(&self.payload),
                &Matrix3::identity(),
                &Vector3::zeros(),
            )
        } else {
            b
        }
    }

    /// Rotation from body i's frame to its parent's at joint position q_i.
    #[inline]
    fn rot(&self, i: usize, qi: f64) -> Matrix3<f64> {
        let l = &self.links[i];
        match l.kind {
            JointKind::Revolute => {
                let turn = Rotation3::from_axis_angle(&Unit::new_unchecked(l.axis), qi);
                l.rot * turn.matrix()
            }
            JointKind::Prismatic => l.rot,
        }
    }

    /// The origin of body i's frame in its parent's at joint position q_i.
    #[inline]
    fn origin(&self, i: usize, qi: f64) -> Vector3<f64> {
        let l = &self.links[i];
        match l.kind {
            JointKind::Revolute => l.pos,
            JointKind::Prismatic => l.pos + l.rot * (l.axis * qi),
        }
    }

    /// Inverse dynamics without friction: the torques that give acceleration q̈ at (q, q̇)
    /// under gravity. `rnea(q, q̇, 0)` is N − τf; `rnea(q, 0, 0)` is g(q).
    pub fn rnea(&self, q: &Vector<N>, qd: &Vector<N>, qdd: &Vector<N>) -> Vector<N> {
        let mut r = [Matrix3::zeros(); N];
        let mut w = [Vector3::zeros(); N];
        let mut f = [Vector3::zeros(); N];
        let mut n = [Vector3::zeros(); N];
        // Outward: angular velocity and acceleration, and the acceleration of each frame's
        // origin, in each body's frame. Gravity: the base accelerates upward at −g.
        let (mut w_p, mut dw_p, mut a_p) = (Vector3::zeros(), Vector3::zeros(), -self.gravity);
        let mut p = [Vector3::zeros(); N];
        for i in 0..N {
            let l = &self.links[i];
            r[i] = self.rot(i, q[i]);
            p[i] = self.origin(i, q[i]);
            let rt = r[i].transpose();
            // The origin of frame i as a point of the parent:
            // a_i = Rᵀ(a_p + α_p × p + ω_p × (ω_p × p)); a prismatic joint adds its sliding
            // (Coriolis 2 ω × d q̇ and d q̈), a revolute one its spin.
            let mut a = rt * (a_p + dw_p.cross(&p[i]) + w_p.cross(&w_p.cross(&p[i])));
            let w_in = rt * w_p;
            let (wi, dwi) = match l.kind {
                JointKind::Revolute => (
                    w_in + l.axis * qd[i],
                    rt * dw_p + l.axis * qdd[i] + w_in.cross(&(l.axis * qd[i])),
                ),
                JointKind::Prismatic => {
                    a += w_in.cross(&(l.axis * qd[i])) * 2.0 + l.axis * qdd[i];
                    (w_in, rt * dw_p)
                }
            };
            let b = self.body(i);
            let ac = a + dwi.cross(&b.com) + wi.cross(&wi.cross(&b.com));
            f[i] = ac * b.mass;
            n[i] = b.inertia * dwi + wi.cross(&(b.inertia * wi)) + b.com.cross(&f[i]);
            w[i] = wi;
            (w_p, dw_p, a_p) = (wi, dwi, a);
        }
        // Inward: each body carries its children's forces, moments about its own origin.
        let mut tau = Vector::<N>::zeros();
        for i in (0..N).rev() {
            if i + 1 < N {
                let (rc, pc) = (r[i + 1], p[i + 1]);
                let fc = rc * f[i + 1];
                f[i] += fc;
                n[i] += rc * n[i + 1] + pc.cross(&fc);
            }
            let l = &self.links[i];
            tau[i] = match l.kind {
                JointKind::Revolute => l.axis.dot(&n[i]),
                JointKind::Prismatic => l.axis.dot(&f[i]),
            } + l.armature * qdd[i];
        }
        let _ = w;
        tau
    }

    /// M(q) by the composite-rigid-body algorithm.
    pub fn crba(&self, q: &Vector<N>) -> Matrix<N> {
        let mut r = [Matrix3::zeros(); N];
        // Composite body of the subtree at i, in frame i: mass, first moment, inertia about the
        // origin.
        let mut cm = [0.0; N];
        let mut ch = [Vector3::zeros(); N];
        let mut cj = [Matrix3::zeros(); N];
        let mut p = [Vector3::zeros(); N];
        for i in 0..N {
            r[i] = self.rot(i, q[i]);
            p[i] = self.origin(i, q[i]);
            let b = self.body(i);
            cm[i] = b.mass;
            ch[i] = b.com * b.mass;
            cj[i] = b.about_origin();
        }
        for i in (1..N).rev() {
            let (rc, p) = (r[i], p[i]);
            let h = rc * ch[i];
            let jr = rc * cj[i] * rc.transpose();
            // Inertia about the parent origin of a body with mass m, first moment h and inertia
            // J' about a point p away: J' + m(pᵀp I − ppᵀ) + 2(pᵀh) I − p hᵀ − h pᵀ.
            let shift = (Matrix3::identity() * p.dot(&p) - p * p.transpose()) * cm[i]
                + Matrix3::identity() * (2.0 * p.dot(&h))
                - p * h.transpose()
                - h * p.transpose();
            cm[i - 1] += cm[i];
            ch[i - 1] += h + p * cm[i];
            cj[i - 1] += jr + shift;
        }
        let mut m = Matrix::<N>::zeros();
        // The force along (prismatic) or moment about (revolute) joint j's axis.
        let project = |j: usize, f: &Vector3<f64>, nm: &Vector3<f64>| {
            let l = &self.links[j];
            match l.kind {
                JointKind::Revolute => l.axis.dot(nm),
                JointKind::Prismatic => l.axis.dot(f),
            }
        };
        for i in 0..N {
            let a = self.links[i].axis;
            // Move the composite along joint i at unit acceleration from rest. Spun about the
            // axis: force α × h, moment about the origin J α. Slid along it: force m a, moment
            // h × a.
            let (mut f, mut nm) = match self.links[i].kind {
                JointKind::Revolute => (a.cross(&ch[i]), cj[i] * a),
                JointKind::Prismatic => (a * cm[i], ch[i].cross(&a)),
            };
            m[(i, i)] = project(i, &f, &nm) + self.links[i].armature;
            for j in (0..i).rev() {
                let (rc, p) = (r[j + 1], p[j + 1]);
                let fp = rc * f;
                nm = rc * nm + p.cross(&fp);
                f = fp;
                let v = project(j, &f, &nm);
                m[(i, j)] = v;
                m[(j, i)] = v;
            }
        }
        m
    }

    /// Position of every body's centre of mass in the base frame.
    pub fn com_positions(&self, q: &Vector<N>) -> [Vector3<f64>; N] {
        let (mut rot, mut pos) = (Matrix3::identity(), Vector3::zeros());
        let mut out = [Vector3::zeros(); N];
        for i in 0..N {
            pos += rot * self.origin(i, q[i]);
            rot *= self.rot(i, q[i]);
            out[i] = pos + rot * self.body(i).com;
        }
        out
    }

    /// Potential energy −Σ m_i gᵀ c_i (zero at the base origin).
    pub fn potential_energy(&self, q: &Vector<N>) -> f64 {
        let c = self.com_positions(q);
        (0..N)
            .map(|i| -self.body(i).mass * self.gravity.dot(&c[i]))
            .sum()
    }

    /// C(q, q̇) in Christoffel form from central differences of M (for checks, not for a 1 ms
    /// cycle: 2n CRBAs): C_ij = Σ_k ½(∂M_ij/∂q_k + ∂M_ik/∂q_j − ∂M_jk/∂q_i) q̇_k.
    pub fn christoffel_c(&self, q: &Vector<N>, qd: &Vector<N>) -> Matrix<N> {
        let h = 1e-6;
        let dm: [Matrix<N>; N] = std::array::from_fn(|k| {
            let (mut a, mut b) = (*q, *q);
            a[k] += h;
            b[k] -= h;
            (self.crba(&a) - self.crba(&b)) / (2.0 * h)
        });
        Matrix::<N>::from_fn(|i, j| {
            (0..N)
                .map(|k| 0.5 * (dm[k][(i, j)] + dm[j][(i, k)] - dm[i][(j, k)]) * qd[k])
                .sum()
        })
    }
}

impl<const N: usize> Manipulator<N> for SerialChain<N> {
    fn param_names(&self) -> &'static [&'static str] {
        &CHAIN_PARAMS[..PAYLOAD_PARAMS.len() + 3 * N.min(8)]
    }

    fn param(&self, index: usize) -> f64 {
        let np = PAYLOAD_PARAMS.len();
        if index < np {
            return self.payload[index];
        }
        let (j, what) = ((index - np) / 3, (index - np) % 3);
        match (self.links.get(j), what) {
            (Some(l), 0) => l.damping,
            (Some(l), 1) => l.friction,
            (Some(l), _) => l.armature,
            (None, _) => f64::NAN,
        }
    }

    fn set_param_unchecked(&mut self, index: usize, value: f64) {
        let np = PAYLOAD_PARAMS.len();
        if index < np {
            self.payload[index] = value;
            return;
        }
        let (j, what) = ((index - np) / 3, (index - np) % 3);
        if let Some(l) = self.links.get_mut(j) {
            match what {
                0 => l.damping = value,
                1 => l.friction = value,
                _ => l.armature = value,
            }
        }
    }

    fn validate(&self) -> Result<(), ParamError> {
        payload_inertial(&self.payload).check("payload")?;
        for (j, l) in self.links.iter().enumerate() {
            for (what, v) in [
                ("damping", l.damping),
                ("friction", l.friction),
                ("armature", l.armature),
            ] {
                if !(v.is_finite() && v >= 0.0) {
                    return Err(ParamError::OutOfRange {
                        name: format!("joint{}.{what}", j + 1),
                        value: v,
                        why: "must be finite and >= 0".into(),
                    });
                }
            }
        }
        for (i, l) in self.links.iter().enumerate() {
            l.body.check(&format!("link {}", i + 1))?;
        }
        // M(q) must be positive definite: checked at q = 0 (a serial chain whose every joint
        // moves some mass is PD everywhere; one that moves none is singular everywhere).
        if self.crba(&Vector::<N>::zeros()).cholesky().is_none() {
            return Err(ParamError::NotPositiveDefinite(
                "some joint moves no mass or inertia (M(0) is singular)".into(),
            ));
        }
        Ok(())
    }

    fn mass(&self, q: &Vector<N>) -> Matrix<N> {
        self.crba(q)
    }

    fn effort_limits(&self) -> Vector<N> {
        Vector::<N>::from_fn(|i, _| self.links[i].effort)
    }

    fn position_range(&self) -> (Vector<N>, Vector<N>) {
        (
            Vector::<N>::from_fn(|i, _| self.links[i].lower),
            Vector::<N>::from_fn(|i, _| self.links[i].upper),
        )
    }

    fn coriolis(&self, q: &Vector<N>, qd: &Vector<N>) -> Matrix<N> {
        self.christoffel_c(q, qd)
    }

    fn gravity(&self, q: &Vector<N>) -> Vector<N> {
        self.rnea(q, &Vector::<N>::zeros(), &Vector::<N>::zeros())
    }

    fn friction(&self, qd: &Vector<N>) -> Vector<N> {
        Vector::<N>::from_fn(|i, _| {
            self.links[i].damping * qd[i] + self.links[i].friction * sign0(qd[i])
        })
    }

    /// One RNEA pass (C q̇ + g) plus friction: what the 1 ms plant step uses.
    fn n_vec(&self, q: &Vector<N>, qd: &Vector<N>) -> Vector<N> {
        self.rnea(q, qd, &Vector::<N>::zeros()) + self.friction(qd)
    }
}
