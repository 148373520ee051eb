use super::*;
use crate::mf::{default_bank, expand};
use nalgebra::{DMatrix, DVector};

fn settings(window: usize) -> EstimatorSettings {
    EstimatorSettings {
        window,
        ts: 1e-3,
        bank: expand(&default_bank()).unwrap(),
        step_m: 1e9,
        step_n0: 1e9,
        step_n1: 1e9,
        eig_floor: 1e-6,
        max_cond: 1e12,
        m_reg: 0.0,
        joint_scale: Vec::new(),
        prefilter: None,
        regressor: Default::default(),
    }
}

/// Distinct, exciting multi-sines, one per joint.
fn q_at<const N: usize>(t: f64) -> [f64; N] {
    std::array::from_fn(|l| {
        let a = l as f64;
        1.0 + 0.3 * a
            + 0.5 * ((30.0 + 17.0 * a) * t).sin()
            + 0.3 * ((71.0 + 23.0 * a) * t + a).cos()
    })
}

/// A symmetric positive definite M̄ for N joints, well away from I.
fn m_true<const N: usize>() -> SMatrix<f64, N, N> {
    SMatrix::from_fn(|i, j| {
        if i == j {
            3.0 + i as f64 * 0.7
        } else {
            0.3 / (1.0 + (i + j) as f64)
        }
    })
}

/// Pushes one window of q and, per joint, the minimum-norm held torque that makes the discretized
/// eq. (9) hold exactly for M̄ = `m`, N̄0, N̄1 for every function of the bank.
fn feed_consistent<const N: usize>(
    est: &mut Estimator<N>,
    w: usize,
    m: &SMatrix<f64, N, N>,
    n0: [f64; N],
    n1: [f64; N],
) {
    let q: Vec<[f64; N]> = (0..=w).map(|i| q_at::<N>(i as f64 * 1e-3)).collect();
    let fc = est.funcs;
    let wt = DMatrix::from_fn(fc, w, |f, i| est.wt[i * MAX_FUNCS + f]);
    let gq = |f: usize, l: usize| {
        (0..=w)
            .map(|i| est.w2[i * MAX_FUNCS + f] * q[i][l])
            .sum::<f64>()
    };
    let qr = wt.transpose().qr();
    let mut taus: Vec<Vec<f64>> = Vec::new();
    for j in 0..N {
        let rhs = DVector::from_fn(fc, |f, _| {
            (0..N).map(|l| m[(j, l)] * gq(f, l)).sum::<f64>()
                + n0[j] * est.i0[f]
                + n1[j] * est.i1[f]
        });
        // τ = Q R⁻ᵀ rhs: the minimum-norm solution of WT·τ = rhs
        let y = qr.r().transpose().solve_lower_triangular(&rhs).unwrap();
        let t = qr.q() * y;
        assert!(
            (&wt * &t - &rhs).norm() < 1e-12 * rhs.norm(),
            "consistent torque"
        );
        taus.push(t.iter().copied().collect());
    }
    est.push(&q[0], &[0.0; N]);
    for i in 1..=w {
        est.push(&q[i], &std::array::from_fn(|j| taus[j][i - 1]));
    }
}

fn recovers_exactly<const N: usize>() {
    let w = 200;
    let mut est = Estimator::<N>::new(settings(w)).unwrap();
    let m = m_true::<N>();
    let n0: [f64; N] = std::array::from_fn(|j| 1.3 - 0.4 * j as f64);
    let n1: [f64; N] = std::array::from_fn(|j| -7.0 + 2.5 * j as f64);
    feed_consistent(&mut est, w, &m, n0, n1);
    assert!(est.ready());
    let rep = est.update();
    assert_eq!(
        rep.flags & (flags::ILL_CONDITIONED | flags::NON_FINITE_SOLVE),
        0,
        "{rep:?}"
    );
    let e = est.estimate();
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-6 * (1.0 + b.abs());
    for j in 0..N {
        for l in 0..N {
            assert!(
                close(e.m[(j, l)], m[(j, l)]),
                "N={N} M{j}{l} {} vs {}",
                e.m[(j, l)],
                m[(j, l)]
            );
        }
        assert!(
            close(e.n0[j], n0[j]),
            "N={N} N0_{j} {} vs {}",
            e.n0[j],
            n0[j]
        );
        assert!(
            close(e.n1[j], n1[j]),
            "N={N} N1_{j} {} vs {}",
            e.n1[j],
            n1[j]
        );
    }
    assert!(rep.residual < 1e-9, "{}", rep.residual);
}

#[test]
fn recovers_m_and_n_exactly_from_consistent_data_for_2_3_and_7_joints() {
    recovers_exactly::<1>();
    recovers_exactly::<2>();
    recovers_exactly::<3>();
    recovers_exactly::<7>();
    recovers_exactly::<8>();
}

/// The stacked system of eq. (10) (N·F equations, (N² + 5N)/2 unknowns), solved by nalgebra's SVD:
/// the reference the factorized solve must equal.
fn stacked_solution<const N: usize>(sys: &System<N>, weight: &[f64; N]) -> (Estimate<N>, f64) {
    let (f, p, nm) = (sys.rows, unknowns(N), N * (N + 1) / 2);
    let mut a = DMatrix::<f64>::zeros(N * f, p);
    let mut b = DVector::<f64>::zeros(N * f);
    for r in 0..f {
        for j in 0..N {
            let row = r * N + j;
            for l in 0..N {
                a[(row, sym_index(N, j, l))] += sys.phi[2 + l][r];
            }
            a[(row, nm + j)] = sys.phi[0][r];
            a[(row, nm + N + j)] = sys.phi[1][r];
            b[row] = sys.b[j][r];
            for c in 0..p {
                a[(row, c)] /= weight[j];
            }
            b[row] /= weight[j];
        }
    }
    let x = a.clone().svd(true, true).solve(&b, 1e-300).unwrap();
    let res = (&a * &x - &b).norm() / b.norm();
    let mut e = Estimate::<N>::initial();
    for j in 0..N {
        for l in 0..N {
            e.m[(j, l)] = x[sym_index(N, j, l)];
        }
        e.n0[j] = x[nm + j];
        e.n1[j] = x[nm + N + j];
    }
    (e, res)
}

fn stacked_residual<const N: usize>(sys: &System<N>, e: &Estimate<N>) -> f64 {
    let (mut r2, mut b2) = (0.0, 0.0);
    for r in 0..sys.rows {
        for j in 0..N {
            let mut v = e.n0[j] * sys.phi[0][r] + e.n1[j] * sys.phi[1][r] - sys.b[j][r];
            for l in 0..N {
                v += e.m[(j, l)] * sys.phi[2 + l][r];
            }
            r2 += v * v;
            b2 += sys.b[j][r] * sys.b[j][r];
        }
    }
    (r2 / b2).sqrt()
}

fn factorized_equals_stacked<const N: usize>() {
    // Inconsistent data (noise on q and τ): the two solves must agree on the least-squares answer
    // and its residual, not only on exact data.
    let w = 200;
    let mut est = Estimator::<N>::new(settings(w)).unwrap();
    let mut rng = 0x9e37_79b9_7f4a_7c15u64;
    let mut noise = move || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        (rng >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    for i in 0..=w + 3 {
        let t = i as f64 * 1e-3;
        let q: [f64; N] = std::array::from_fn(|l| q_at::<N>(t)[l] + 1e-3 * noise());
        let tau: [f64; N] =
            std::array::from_fn(|j| (5.0 + j as f64) * (11.0 * t + j as f64).sin() + noise());
        est.push(&q, &tau);
    }
    let sys = est.assemble();
    let (x, rep) = solve(&sys, 1e12, &[1.0; N]);
    let x = x.unwrap_or_else(|| panic!("N={N}: {rep:?}"));
    let (y, res) = stacked_solution(&sys, &[1.0; N]);
    // Both are minimizers: the same residual to rounding, whether the factorized solve reports it
    // or the stacked system is evaluated at its answer.
    let mine = stacked_residual(&sys, &x);
    assert!(
        (mine - res).abs() <= 1e-10 * res,
        "N={N}: residual {mine} vs {res}"
    );
    assert!(
        (rep.residual - res).abs() <= 1e-10 * res,
        "N={N}: reported {} vs {res}",
        rep.residual
    );
    // And the same answer, to what the conditioning allows (the 7-joint window is flat in some
    // directions: there the two differ by ~1e-5 relative with equal residuals).
    let scale = y.m.amax().max(y.n0.amax()).max(y.n1.amax());
    let diff = (x.m - y.m)
        .amax()
        .max((x.n0 - y.n0).amax())
        .max((x.n1 - y.n1).amax());
    // 8 joints: 10 unknowns per joint from 15 functions, the solution is not unique and only
    // the residual (checked above) and the symmetry (below) are defined.
    let tol = match N {
        0..=3 => Some(1e-9),
        4..=7 => Some(1e-4),
        _ => None,
    };
    if let Some(tol) = tol {
        assert!(
            diff <= tol * scale,
            "N={N}: factorized and stacked differ by {diff} (scale {scale})"
        );
    }
    assert!(x.m == x.m.transpose());
}

#[test]
fn the_weighted_factorized_solve_is_the_weighted_stacked_solution() {
    let w = 200;
    let mut est = Estimator::<3>::new(settings(w)).unwrap();
    for i in 0..=w + 3 {
        let t = i as f64 * 1e-3;
        let q = q_at::<3>(t);
        let tau: [f64; 3] = std::array::from_fn(|j| {
            (5.0 + j as f64) * (11.0 * t + j as f64).sin() + (97.0 * t).cos()
        });
        est.push(&q, &tau);
    }
    let sys = est.assemble();
    let weight = [4.0, 0.3, 0.01];
    let (x, _) = solve(&sys, 1e12, &weight);
    let x = x.unwrap();
    let (y, _) = stacked_solution(&sys, &weight);
    let (u, _) = solve(&sys, 1e12, &[1.0; 3]);
    let u = u.unwrap();
    let scale = y.m.amax().max(y.n0.amax()).max(y.n1.amax());
    let diff = (x.m - y.m)
        .amax()
        .max((x.n0 - y.n0).amax())
        .max((x.n1 - y.n1).amax());
    assert!(
        diff <= 1e-9 * scale,
        "weighted: differ by {diff} (scale {scale})"
    );
    // and the weights matter: the unweighted answer is another one
    assert!((u.m - y.m).amax() > 1e-6 * scale);
}

#[test]
fn the_factorized_solve_is_the_stacked_least_squares_solution() {
    factorized_equals_stacked::<1>();
    factorized_equals_stacked::<2>();
    factorized_equals_stacked::<3>();
    factorized_equals_stacked::<6>();
    factorized_equals_stacked::<7>();
    factorized_equals_stacked::<8>();
}

#[test]
fn symmetric_least_squares_matches_a_brute_force_solve() {
    // min ‖A M − D‖ over symmetric M, 3×3: the reference is the 9×6 linear least squares.
    let a = SMatrix::<f64, 3, 3>::new(2.0, 0.3, -1.0, 0.0, 1.5, 0.4, 0.0, 0.0, 0.7);
    let d = SMatrix::<f64, 3, 3>::new(1.0, 2.0, 0.5, -0.3, 0.9, 1.1, 0.2, -0.8, 0.6);
    let m = symmetric_ls(&a, &d).unwrap();
    let mut big = DMatrix::<f64>::zeros(9, 6);
    let mut rhs = DVector::<f64>::zeros(9);
    for i in 0..3 {
        for j in 0..3 {
            let row = i * 3 + j;
            // (A M)_ij = Σ_l A_il M_lj
            for l in 0..3 {
                big[(row, sym_index(3, l, j))] += a[(i, l)];
            }
            rhs[row] = d[(i, j)];
        }
    }
    let x = big.svd(true, true).solve(&rhs, 1e-300).unwrap();
    for i in 0..3 {
        for j in 0..3 {
            assert!((m[(i, j)] - x[sym_index(3, i, j)]).abs() < 1e-12, "{m}");
        }
    }
    // A singular A leaves M undetermined in some direction: None, not garbage.
    assert!(symmetric_ls(
        &SMatrix::<f64, 2, 2>::zeros(),
        &SMatrix::<f64, 2, 2>::identity()
    )
    .is_none());
}

/// The identifiable-subspace update: a window that excites M̄ in one direction only (σ = 1
/// there, 1e-4 across it) and whose data across it is pure error. The plain least squares
/// takes the error as M̄; drawn toward the estimate in force, M̄ follows the data along the
/// excited direction and keeps the previous estimate across it. The same solve with the
/// regularization brute-forced (the 6-unknown stacked problem plus μ‖M − P‖²) agrees.
#[test]
fn a_partly_excited_window_updates_m_only_where_it_is_excited() {
    let th = 0.3f64;
    let (c, s) = (th.cos(), th.sin());
    let u = SMatrix::<f64, 2, 2>::new(c, -s, s, c);
    let v = SMatrix::<f64, 2, 2>::new(0.8, -0.6, 0.6, 0.8);
    let a = u * SMatrix::<f64, 2, 2>::from_diagonal(&SVector::from([1.0, 1e-4])) * v.transpose();
    let m_true = SMatrix::<f64, 2, 2>::new(3.0, 0.4, 0.4, 0.5);
    // the estimate in force: off by −0.7 along the excited direction and +0.5 across it
    let prior = m_true - v.column(0) * v.column(0).transpose() * 0.7
        + v.column(1) * v.column(1).transpose() * 0.5;
    // the data: A M_true, plus an error of 1e-3 in the direction the window hardly sees
    let err = u.column(1) * v.column(1).transpose() * 1e-3;
    let d = a * m_true + err;
    let plain = symmetric_ls(&a, &d).unwrap();
    let reg = symmetric_ls_toward(&a, &d, Some((&prior, 1e-2))).unwrap();
    let (v1, v2) = (v.column(0), v.column(1));
    let along = |m: &SMatrix<f64, 2, 2>| (v1.transpose() * m * v1)[0];
    let across = |m: &SMatrix<f64, 2, 2>| (v2.transpose() * m * v2)[0];
    // excited direction: both recover the truth
    assert!((along(&plain) - along(&m_true)).abs() < 1e-6, "{plain}");
    assert!((along(&reg) - along(&m_true)).abs() < 1e-3, "{reg}");
    assert!((along(&prior) - along(&m_true)).abs() > 0.5);
    // the other: the plain solve is thrown off by the error (1e-3 / 1e-4 = 10), the
    // regularized one keeps the prior
    assert!((across(&plain) - across(&m_true)).abs() > 5.0, "{plain}");
    // (the error's own share across is σ₂·1e-3/μ = 1e-3)
    assert!(
        (across(&reg) - across(&prior)).abs() < 2e-3,
        "{reg} vs {prior}"
    );
    assert!((across(&prior) - across(&m_true)).abs() > 0.4);
    // brute force: rows of A M − D and √μ (M − P), M symmetric (3 unknowns)
    let mu = (1e-2f64 * 1.0).powi(2);
    let mut big = DMatrix::<f64>::zeros(8, 3);
    let mut rhs = DVector::<f64>::zeros(8);
    for i in 0..2 {
        for j in 0..2 {
            let row = i * 2 + j;
            for l in 0..2 {
                big[(row, sym_index(2, l, j))] += a[(i, l)];
            }
            rhs[row] = d[(i, j)];
            big[(4 + row, sym_index(2, i, j))] += mu.sqrt();
            rhs[4 + row] = mu.sqrt() * prior[(i, j)];
        }
    }
    let x = big.svd(true, true).solve(&rhs, 1e-300).unwrap();
    for i in 0..2 {
        for j in 0..2 {
            assert!(
                (reg[(i, j)] - x[sym_index(2, i, j)]).abs() < 1e-9,
                "{reg} vs {x}"
            );
        }
    }
}

#[test]
fn the_step_bound_clips_each_entry_to_delta_per_cycle_and_says_so() {
    // Excited, consistent data for M̄ = [4.4 0.6; 0.6 0.25]: the raw solve is that M̄, but
    // from M̄ = I each entry may move by δ = 0.02 only: M11 1 → 1.02, M12 0 → 0.02,
    // M22 1 → 0.98; N̄0 by 0.5 at most (1.3 → 0.5, −0.4 stays −0.4).
    let w = 100;
    let mut s = settings(w);
    (s.step_m, s.step_n0, s.step_n1) = (0.02, 0.5, 10.0);
    let mut est = Estimator::<2>::new(s).unwrap();
    let m = SMatrix::<f64, 2, 2>::new(4.4, 0.6, 0.6, 0.25);
    feed_consistent(&mut est, w, &m, [1.3, -0.4], [-7.0, 2.5]);
    let rep = est.update();
    assert_ne!(rep.flags & flags::STEP_CLIPPED, 0, "{rep:?}");
    assert_eq!(
        rep.flags & (flags::ILL_CONDITIONED | flags::NON_FINITE_SOLVE),
        0
    );
    let e = est.estimate();
    let close = |a: f64, b: f64| (a - b).abs() < 1e-9;
    assert!(
        close(e.m[(0, 0)], 1.02) && close(e.m[(0, 1)], 0.02),
        "{}",
        e.m
    );
    assert!(
        close(e.m[(1, 0)], 0.02) && close(e.m[(1, 1)], 0.98),
        "{}",
        e.m
    );
    assert!(close(e.n0[0], 0.5) && close(e.n0[1], -0.4), "{:?}", e.n0);
    // Within δ = 10 from 0, so not clipped: the raw solve (exact to the solver's rounding).
    let near = |a: f64, b: f64| (a - b).abs() < 1e-6;
    assert!(near(e.n1[0], -7.0) && near(e.n1[1], 2.5), "{:?}", e.n1);
}

#[test]
fn symmetric_packing_for_two_and_three_joints() {
    assert_eq!(
        [
            sym_index(2, 0, 0),
            sym_index(2, 0, 1),
            sym_index(2, 1, 0),
            sym_index(2, 1, 1)
        ],
        [0, 1, 1, 2]
    );
    for n in 1..=8 {
        let idx: Vec<usize> = (0..n)
            .flat_map(|j| (j..n).map(move |l| sym_index(n, j, l)))
            .collect();
        assert_eq!(idx, (0..n * (n + 1) / 2).collect::<Vec<_>>(), "n = {n}");
    }
    assert_eq!(unknowns(2), 7);
    assert_eq!(unknowns(7), 42);
}

#[test]
fn identity_before_the_first_full_window_and_bounded_steps_after() {
    let mut s = settings(50);
    s.step_m = 0.02;
    let mut est = Estimator::<2>::new(s).unwrap();
    for i in 0..50 {
        est.push(&[i as f64 * 1e-3, 0.0], &[1.0, 1.0]);
        assert_eq!(est.update().flags, flags::WARMING_UP);
        assert_eq!(est.estimate().m, SMatrix::<f64, 2, 2>::identity());
    }
    // constant torque and a ramp in q: no excitation of M̄ (hat rule gives 0), so the raw
    // solve may do anything, but no entry of M̄ may move by more than 0.02 in one cycle.
    for i in 50..60 {
        let before = est.estimate().m;
        est.push(&[i as f64 * 1e-3, 0.0], &[1.0, 1.0]);
        let rep = est.update();
        assert_eq!(rep.flags & flags::WARMING_UP, 0);
        let d = est.estimate().m - before;
        assert!(d.iter().all(|v| v.abs() <= 0.02 + 1e-12), "{d}");
    }
}

#[test]
fn a_window_without_excitation_keeps_m_bar_and_still_learns_n_bar() {
    // q constant: the hat rule gives ∫g″q = 0 for every function, so M̄'s columns are zero and
    // the window says nothing of M̄. Its torque is still N̄: τ = (0.5, 0.1) = N̄0, N̄1 = 0.
    let mut est = Estimator::<2>::new(settings(50)).unwrap();
    for _ in 0..60 {
        est.push(&[1.0, 2.0], &[0.5, 0.1]);
    }
    let rep = est.update();
    assert_eq!(rep.flags & flags::ILL_CONDITIONED, 0, "{rep:?}");
    assert_ne!(rep.flags & flags::M_HELD, 0, "{rep:?}");
    let e = est.estimate();
    assert_eq!(e.m, Estimate::<2>::initial().m, "M̄ kept");
    // One bounded step (0.5 Nm) reaches 0.5 and 0.1 exactly: N̄0 + N̄1·T = τ.
    assert!(
        (e.n0[0] - 0.5).abs() < 1e-9 && (e.n0[1] - 0.1).abs() < 1e-9,
        "{e:?}"
    );
    assert!(e.n1.iter().all(|v| v.abs() < 1e-6), "{e:?}");
    // Seven joints, two moving identically (collinear M̄ columns): M̄ kept, N̄ still updated.
    let mut est = Estimator::<7>::new(settings(50)).unwrap();
    for i in 0..60 {
        let mut q = q_at::<7>(i as f64 * 1e-3);
        q[4] = q[3];
        est.push(&q, &[0.5; 7]);
    }
    let sys = est.assemble();
    let rep = est.update();
    assert_ne!(rep.flags & flags::M_HELD, 0, "{rep:?}");
    assert_eq!(est.estimate().m, Estimate::<7>::initial().m);
    // N̄ is the least squares in N̄ alone with M̄ = I held (the settings bound no step):
    // min ‖[∫g, ∫g·s] x − (∫gτ_j − Σ_l ∫g″q_l M̄_lj)‖, solved here independently by SVD.
    let f = sys.rows;
    let a = nalgebra::DMatrix::from_fn(f, 2, |r, c| sys.phi[c][r]);
    for j in 0..7 {
        let rhs = nalgebra::DVector::from_fn(f, |r, _| {
            sys.b[j][r]
                - (0..7)
                    .map(|l| sys.phi[2 + l][r] * if l == j { 1.0 } else { 0.0 })
                    .sum::<f64>()
        });
        let x = a.clone().svd(true, true).solve(&rhs, 1e-300).unwrap();
        let e = est.estimate();
        let tol = 1e-7 * x.amax().max(1.0);
        assert!(
            (e.n0[j] - x[0]).abs() < tol && (e.n1[j] - x[1]).abs() < tol,
            "joint {j}: N̄ ({}, {}) vs ({}, {})",
            e.n0[j],
            e.n1[j],
            x[0],
            x[1]
        );
    }
}

#[test]
fn a_window_that_determines_nothing_is_ill_conditioned_and_keeps_the_estimate() {
    // No samples at all in the N̄ columns' span cannot happen with real functions; a solve
    // without a held M̄ (the plain `solve`) on a window without excitation finds nothing.
    let mut est = Estimator::<2>::new(settings(50)).unwrap();
    for _ in 0..60 {
        est.push(&[1.0, 2.0], &[0.5, 0.1]);
    }
    let sys = est.assemble();
    let (x, rep) = solve(&sys, 1e8, &[1.0; 2]);
    assert!(x.is_none());
    assert_ne!(rep.flags & flags::ILL_CONDITIONED, 0, "{rep:?}");
}

#[test]
fn non_finite_samples_never_reach_the_estimate() {
    let mut est = Estimator::<2>::new(settings(50)).unwrap();
    for i in 0..60 {
        let v = if i == 55 {
            f64::NAN
        } else {
            (i as f64 * 0.05).sin()
        };
        est.push(&[v, v * 0.5], &[v, 1.0]);
    }
    let rep = est.update();
    assert_ne!(rep.flags & flags::NON_FINITE_SOLVE, 0, "{rep:?}");
    assert_eq!(est.estimate(), &Estimate::initial());
}

#[test]
fn eigen_floor_lifts_an_indefinite_matrix() {
    let mut m = SMatrix::<f64, 2, 2>::new(1.0, 2.0, 2.0, 1.0); // eigenvalues 3, −1
    assert!(floor_eigenvalues(&mut m, 0.05));
    let e = m.symmetric_eigenvalues();
    // shifted by 1.05: eigenvalues 4.05 and 0.05
    assert!(
        (e.min() - 0.05).abs() < 1e-8 && (e.max() - 4.05).abs() < 1e-8,
        "{e}"
    );
    assert!(!floor_eigenvalues(&mut m, 0.01));
}

#[test]
fn too_few_or_too_many_functions_and_joints_are_errors() {
    let mut s = settings(50);
    s.bank.truncate(3);
    assert_eq!(
        Estimator::<2>::new(s.clone()).err(),
        Some(EstimatorError::Underdetermined {
            functions: 3,
            joints: 2,
            need: 4
        })
    );
    s.bank.truncate(8);
    assert!(Estimator::<1>::new(s.clone()).is_ok());
    let mut s = settings(50);
    s.bank.truncate(8);
    assert!(matches!(
        Estimator::<7>::new(s),
        Err(EstimatorError::Underdetermined { need: 9, .. })
    ));
    let mut s = settings(50);
    let extra = s.bank[0];
    s.bank.extend([extra, extra]);
    assert_eq!(
        Estimator::<2>::new(s).err(),
        Some(EstimatorError::TooManyFunctions {
            functions: 17,
            cap: MAX_FUNCS
        })
    );
    assert_eq!(
        Estimator::<0>::new(settings(50)).err(),
        Some(EstimatorError::Joints(0))
    );
    assert_eq!(
        Estimator::<9>::new(settings(50)).err(),
        Some(EstimatorError::Joints(9))
    );
}

#[test]
fn step_bounds_scale_with_each_joints_initial_inertia() {
    // Joint scales 4 and 0.01: M̄11 may move by 0.02·4, M̄12 by 0.02·√0.04, M̄22 by 0.02·0.01.
    let w = 100;
    let mut s = settings(w);
    (s.step_m, s.step_n0, s.step_n1) = (0.02, 0.5, 10.0);
    s.joint_scale = vec![4.0, 0.01];
    let mut est = Estimator::<2>::new(s.clone()).unwrap();
    let m = SMatrix::<f64, 2, 2>::new(9.0, 0.6, 0.6, 2.0);
    feed_consistent(&mut est, w, &m, [30.0, -0.4], [-70.0, 2.5]);
    let before = *est.estimate();
    assert_ne!(est.update().flags & flags::STEP_CLIPPED, 0);
    let d = est.estimate().m - before.m;
    let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
    assert!(
        close(d[(0, 0)], 0.08) && close(d[(0, 1)], 0.004) && close(d[(1, 1)], 0.0002),
        "{d}"
    );
    assert!(close(est.estimate().n0[0], 2.0) && close(est.estimate().n0[1], -0.005));
    s.joint_scale = vec![1.0];
    assert_eq!(
        Estimator::<2>::new(s.clone()).err(),
        Some(EstimatorError::BadSetting("joint_scale"))
    );
    s.joint_scale = vec![1.0, f64::NAN];
    assert!(Estimator::<2>::new(s).is_err());
}

#[test]
fn the_eigenvalue_floor_lifts_each_joint_in_proportion_to_its_scale() {
    // Scales 1.5 and 0.005 (shoulder, wrist); an M̄ made indefinite by its off-diagonal entry.
    // The floor acts on S^-1/2 M̄ S^-1/2, so the wrist's diagonal moves by ~0.005·x, not by x.
    let mut s = settings(50);
    s.joint_scale = vec![1.5, 0.005];
    s.eig_floor = 0.05;
    let mut est = Estimator::<2>::new(s).unwrap();
    let before = SMatrix::<f64, 2, 2>::new(1.5, 0.2, 0.2, 0.005); // det < 0
    est.est.m = before;
    let fl = est.bounded_step(&Estimate {
        m: before,
        n0: SVector::zeros(),
        n1: SVector::zeros(),
    });
    assert_ne!(fl & flags::EIG_FLOOR, 0);
    let m = est.estimate().m;
    let ev = m.symmetric_eigenvalues();
    assert!(ev.min() > 0.0, "{m}");
    // the wrist's diagonal stays of its order; an unscaled shift would have added ≥ 0.02 to both
    assert!(m[(1, 1)] < 0.04 && m[(1, 1)] >= 0.005, "{m}");
    // and in the scaled space the smallest eigenvalue is the floor
    let scale = [1.5f64, 0.005];
    let sc = SMatrix::<f64, 2, 2>::from_fn(|i, j| m[(i, j)] / (scale[i] * scale[j]).sqrt());
    assert!(
        (sc.symmetric_eigenvalues().min() - 0.05).abs() < 1e-6,
        "{sc}"
    );
}

/// Continuous signals of a 2-joint "arm" with constant M̄, N̄ = n0 + n1·t: q a multi-sine, q̇ its
/// exact derivative, τ the exact mean of M q̈ + N over each held interval. `q_noise` adds the
/// paper's 173 Hz sinusoid to the measured q only.
fn run_physical(
    regressor: Regressor,
    q_noise: f64,
    prefilter: Option<(f64, usize)>,
) -> Estimate<2> {
    let m = m_true::<2>();
    let (n0, n1) = ([1.5, -0.7], [4.0, 2.0]);
    let q = |t: f64| -> [f64; 2] { q_at::<2>(t) };
    let qd = |t: f64| -> [f64; 2] {
        std::array::from_fn(|l| {
            let a = l as f64;
            0.5 * (30.0 + 17.0 * a) * ((30.0 + 17.0 * a) * t).cos()
                - 0.3 * (71.0 + 23.0 * a) * ((71.0 + 23.0 * a) * t + a).sin()
        })
    };
    let mut s = settings(50);
    s.regressor = regressor;
    s.prefilter = prefilter;
    let mut est = Estimator::<2>::new(s).unwrap();
    let ts = 1e-3;
    for i in 0..400usize {
        let t = i as f64 * ts;
        let tau: [f64; 2] = if i == 0 {
            [0.0; 2]
        } else {
            let dv: SVector<f64, 2> = (SVector::from(qd(t)) - SVector::from(qd(t - ts))) / ts;
            let mid = t - ts / 2.0;
            std::array::from_fn(|j| (m * dv)[j] + n0[j] + n1[j] * mid)
        };
        let mut qm = q(t);
        for (l, v) in qm.iter_mut().enumerate() {
            *v += q_noise * (2.0 * std::f64::consts::PI * 173.0 * t + l as f64).sin();
        }
        est.push_full(&qm, &qd(t), &tau);
        est.update();
    }
    *est.estimate()
}

#[test]
fn the_velocity_regressor_recovers_m_where_q_noise_biases_the_paper_s() {
    let m = m_true::<2>();
    let err = |e: &Estimate<2>| (e.m - m).norm() / m.norm();
    // noise-free, both forms are ∫g q̈ of the same motion
    let clean_p = err(&run_physical(Regressor::Position, 0.0, None));
    let clean_v = err(&run_physical(Regressor::Velocity, 0.0, None));
    assert!(clean_p < 0.01 && clean_v < 0.01, "{clean_p} {clean_v}");
    // 0.03 rad at 173 Hz on q (the paper's hp30 on q is ~0.033 rad RMS): through the second
    // derivative it swamps a 50 ms window; the velocity form never sees q
    let noisy_p = err(&run_physical(Regressor::Position, 0.03, None));
    let noisy_v = err(&run_physical(Regressor::Velocity, 0.03, None));
    assert!(noisy_p > 0.1, "position regressor under q noise: {noisy_p}");
    assert!(
        noisy_v < 0.01,
        "velocity regressor under q noise: {noisy_v}"
    );
    // the pre-filter takes most of the 173 Hz out of the position form
    let filtered = err(&run_physical(Regressor::Position, 0.03, Some((40.0, 4))));
    assert!(filtered < noisy_p / 5.0, "{filtered} vs {noisy_p}");
}

#[test]
fn the_numerical_rank_counts_singular_values_within_the_accepted_condition() {
    let th = 0.7f64;
    let (c, s) = (th.cos(), th.sin());
    let rot = SMatrix::<f64, 3, 3>::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0);
    let other = SMatrix::<f64, 3, 3>::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c);
    let with =
        |sig: [f64; 3]| rot * SMatrix::<f64, 3, 3>::from_diagonal(&SVector::from(sig)) * other;
    assert_eq!(numerical_rank(&with([2.0, 1.0, 0.5]), 1e8), 3);
    // σ_min / σ_max = 5e-10: below 1 / max_cond at 1e8, within it at 1e10
    assert_eq!(numerical_rank(&with([2.0, 1e-3, 1e-9]), 1e8), 2);
    assert_eq!(numerical_rank(&with([2.0, 1e-3, 1e-9]), 1e10), 3);
    assert_eq!(numerical_rank(&with([2.0, 0.0, 0.0]), 1e8), 1);
    assert_eq!(numerical_rank(&SMatrix::<f64, 3, 3>::zeros(), 1e8), 0);
    let mut bad = with([1.0, 1.0, 1.0]);
    bad[(1, 2)] = f64::NAN;
    assert_eq!(numerical_rank(&bad, 1e8), 0);
}

#[test]
fn a_window_that_excites_one_joint_only_as_an_affine_motion_reports_the_rank_it_determines() {
    // Three joints; joint 3's ∫g″q column is exactly ∫g·(a + b·s), the span of the N̄ columns,
    // as a smooth motion's q̈ nearly is over a short window: M̄'s third direction is not
    // determined, the other two are.
    let f = 12;
    let mut sys = System::<3>::zeros(f);
    for r in 0..f {
        let x = r as f64 / f as f64;
        sys.phi[0][r] = 1.0 + 0.1 * x; // ∫g
        sys.phi[1][r] = 0.3 * x - 0.2 * x * x; // ∫g·s
        sys.phi[2][r] = (5.0 * x).sin(); // joint 1
        sys.phi[3][r] = (9.0 * x + 1.0).cos(); // joint 2
        sys.phi[4][r] = 0.5 * sys.phi[0][r] - 2.0 * sys.phi[1][r]; // joint 3: affine
        for j in 0..3 {
            sys.b[j][r] = sys.phi[2 + j][r] + 0.1 * sys.phi[0][r];
        }
    }
    let w = [1.0; 3];
    let (est, rep) = solve(&sys, 1e8, &w);
    assert_eq!(rep.m_rank, 2, "{rep:?}");
    assert!(
        est.is_none() && rep.flags & flags::ILL_CONDITIONED != 0,
        "{rep:?}"
    );
    // Given the M̄ in force, N̄ is still learned and M̄ held: the rank says how much was seen.
    let held = SMatrix::<f64, 3, 3>::identity();
    let (est, rep) = solve_given(&sys, 1e8, &w, Some(&held));
    assert_eq!(rep.m_rank, 2);
    assert!(est.is_some() && rep.flags & flags::M_HELD != 0, "{rep:?}");
    // Joint 3 moving with content of its own: all three determined.
    for r in 0..f {
        let x = r as f64 / f as f64;
        sys.phi[4][r] = (13.0 * x).sin() * x;
    }
    let (est, rep) = solve(&sys, 1e8, &w);
    assert_eq!(rep.m_rank, 3, "{rep:?}");
    assert!(est.is_some(), "{rep:?}");
}
