//! Classical RK4 over one sample period with the torque held (zero-order hold), split into
//! `substeps` equal steps. State x = (q, q̇), ẋ = (q̇, M⁻¹(τ − N)).

use dynamics::{Manipulator, Vector};

/// Integrates `model` from (q, q̇) over `dt` seconds with constant `tau`, in `substeps` RK4 steps.
pub fn rk4<M: Manipulator<N>, const N: usize>(
    model: &M,
    q: &mut Vector<N>,
    qd: &mut Vector<N>,
    tau: &Vector<N>,
    dt: f64,
    substeps: u32,
) {
    let n = substeps.max(1);
    let h = dt / n as f64;
    for _ in 0..n {
        let (q0, v0) = (*q, *qd);
        let a1 = model.forward(&q0, &v0, tau);
        let (q2, v2) = (q0 + v0 * (h / 2.0), v0 + a1 * (h / 2.0));
        let a2 = model.forward(&q2, &v2, tau);
        let (q3, v3) = (q0 + v2 * (h / 2.0), v0 + a2 * (h / 2.0));
        let a3 = model.forward(&q3, &v3, tau);
        let (q4, v4) = (q0 + v3 * h, v0 + a3 * h);
        let a4 = model.forward(&q4, &v4, tau);
        *q = q0 + (v0 + v2 * 2.0 + v3 * 2.0 + v4) * (h / 6.0);
        *qd = v0 + (a1 + a2 * 2.0 + a3 * 2.0 + a4) * (h / 6.0);
    }
}

/// The fewest RK4 substeps per period `dt` (at least `floor`) that keep the integration stable
/// at every posture given: classical RK4 is stable for a decaying mode λ while |λ h| < 2.78;
/// this keeps |λ h| ≤ 1.5. The fastest mode of a damped arm is the largest eigenvalue of
/// M⁻¹ D (damping over inertia: a published xArm7 wrist has 10 N·m·s/rad on 7e-4 kg·m², about
/// 1.5e4 /s, which four substeps of 1 ms integrate into a blow-up). It is found generically, as
/// the spectral radius of ∂q̈/∂q̇ by central differences at a small velocity (so Coulomb
/// friction, discontinuous at 0, does not switch inside the difference).
pub fn stable_substeps<M: Manipulator<N>, const N: usize>(
    model: &M,
    postures: &[Vector<N>],
    dt: f64,
    floor: u32,
) -> u32 {
    let (h, v0) = (1e-6, Vector::<N>::repeat(1e-3));
    let tau = Vector::<N>::zeros();
    let mut rate = 0.0f64;
    for q in postures {
        // Dynamic: set-up code, and nalgebra's eigen-solver is not generic over const N.
        let mut jac = nalgebra::DMatrix::<f64>::zeros(N, N);
        for j in 0..N {
            let (mut a, mut b) = (v0, v0);
            a[j] += h;
            b[j] -= h;
            let col = (model.forward(q, &a, &tau) - model.forward(q, &b, &tau)) / (2.0 * h);
            for i in 0..N {
                jac[(i, j)] = col[i];
            }
        }
        if jac.iter().all(|x| x.is_finite()) {
            rate = rate.max(spectral_radius(jac));
        }
    }
    let need = (rate * dt / 1.5).ceil();
    if need.is_finite() {
        (need as u32).clamp(floor, 1000)
    } else {
        floor
    }
}

/// The spectral radius of `jac`, or an upper bound of it (the largest absolute row sum) when
/// the Schur iteration does not converge within its limit. nalgebra's `complex_eigenvalues`
/// iterates without one, and on an undamped arm's near-zero Jacobian (urdf-rs's sample robot)
/// it never returned; the bound can only ask for more substeps, never fewer.
fn spectral_radius(jac: nalgebra::DMatrix<f64>) -> f64 {
    let bound = jac
        .row_iter()
        .map(|r| r.iter().map(|x| x.abs()).sum::<f64>())
        .fold(0.0, f64::max);
    match jac.try_schur(f64::EPSILON, 10_000) {
        Some(s) => s
            .complex_eigenvalues()
            .iter()
            .map(|e| e.norm())
            .fold(0.0, f64::max),
        None => bound,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dynamics::{Manipulator, Planar2};

    #[test]
    fn constant_inertia_gives_the_hand_computed_parabola() {
        // MX2 = MY2 = 0 and no friction: M = [[ZZ1R+ZZ2, ZZ2], [ZZ2, ZZ2]] constant, C = 0, so
        // q̈ = M⁻¹τ is constant and q(t) = q0 + q̇0 t + ½ q̈ t², which RK4 reproduces exactly.
        let m = Planar2 {
            x: [3.9, 0.25, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            l: 1.0,
        };
        // det M = 4.15·0.25 − 0.25² = 0.975; M⁻¹ = [[0.25, −0.25], [−0.25, 4.15]] / 0.975
        // τ = (1, 0.5): q̈ = (0.25 − 0.125, −0.25 + 2.075) / 0.975 = (0.128205…, 1.871794…)
        let qdd = [0.125 / 0.975, 1.825 / 0.975];
        let mut q = Vector::<2>::new(0.1, -0.2);
        let mut qd = Vector::<2>::new(0.5, 0.25);
        rk4(&m, &mut q, &mut qd, &Vector::<2>::new(1.0, 0.5), 0.001, 1);
        let t = 0.001;
        for j in 0..2 {
            let q0 = [0.1, -0.2][j];
            let v0 = [0.5, 0.25][j];
            assert!((q[j] - (q0 + v0 * t + 0.5 * qdd[j] * t * t)).abs() < 1e-15);
            assert!((qd[j] - (v0 + qdd[j] * t)).abs() < 1e-15);
        }
    }

    #[test]
    fn stiff_damping_gets_the_substeps_that_keep_rk4_stable() {
        // Planar arm with constant M (MX2 = MY2 = 0) and FV2 = 50 on ZZ2 = 0.005 (plus
        // coupling): M⁻¹D has a mode near FV2 / ZZ2·(1 + small) ≈ 1e4 /s, so 1 ms needs
        // ceil(1e4 · 1e-3 / 1.5) ≈ 7 substeps; the paper's own arm needs no more than 4.
        let stiff = Planar2 {
            x: [3.9, 0.005, 0.0, 0.0, 0.3, 0.0, 50.0, 0.0],
            l: 1.0,
        };
        let q = [Vector::<2>::new(0.3, 0.2)];
        let n = stable_substeps(&stiff, &q, 1e-3, 4);
        assert!((7..=8).contains(&n), "{n}");
        assert_eq!(stable_substeps(&Planar2::default(), &q, 1e-3, 4), 4);
        // And with those substeps a free decay stays bounded; with 1 it blows up.
        let run = |sub: u32| {
            let (mut q, mut qd) = (Vector::<2>::new(0.3, 0.2), Vector::<2>::new(0.0, 1.0));
            for _ in 0..200 {
                rk4(&stiff, &mut q, &mut qd, &Vector::<2>::zeros(), 1e-3, sub);
            }
            qd.norm()
        };
        assert!(run(n) < 1.0, "{}", run(n));
        assert!(!(run(1) < 1e3), "{}", run(1));
    }

    #[test]
    fn one_step_agrees_with_a_second_method() {
        // Second method: explicit midpoint (RK2) with 20 000 substeps, error O(h²) ≈ 1e-15.
        let m = Planar2::default();
        let tau = Vector::<2>::new(3.0, -1.0);
        let (mut q, mut qd) = (Vector::<2>::new(0.4, 1.3), Vector::<2>::new(1.2, -2.0));
        let (mut qm, mut qdm) = (q, qd);
        rk4(&m, &mut q, &mut qd, &tau, 0.001, 4);
        let n = 20_000;
        let h = 0.001 / n as f64;
        for _ in 0..n {
            let a = m.forward(&qm, &qdm, &tau);
            let (qh, vh) = (qm + qdm * (h / 2.0), qdm + a * (h / 2.0));
            let ah = m.forward(&qh, &vh, &tau);
            qm += vh * h;
            qdm += ah * h;
        }
        assert!((q - qm).norm() < 1e-12, "{} vs {}", q, qm);
        assert!((qd - qdm).norm() < 1e-9, "{} vs {}", qd, qdm);
    }

    #[test]
    fn without_friction_kinetic_energy_changes_by_the_work_of_tau() {
        // τ constant over the step, so the work ∫τ·q̇ dt = τ·(q1 − q0) exactly.
        let mut m = Planar2::default();
        for i in 4..8 {
            m.x[i] = 0.0;
        }
        let tau = Vector::<2>::new(2.0, -0.7);
        let (mut q, mut qd) = (Vector::<2>::new(0.2, 0.9), Vector::<2>::new(-0.5, 1.5));
        for _ in 0..1000 {
            let (q0, e0) = (q, m.kinetic_energy(&q, &qd));
            rk4(&m, &mut q, &mut qd, &tau, 0.001, 4);
            let work = tau.dot(&(q - q0));
            let de = m.kinetic_energy(&q, &qd) - e0;
            assert!((de - work).abs() < 1e-10, "ΔE {de} vs W {work}");
        }
    }
}
