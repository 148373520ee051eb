//! The window's least squares, solved in its factorized form (module docs of
//! [`super`]): the shared QR, the symmetric M̄ block by a small SVD, the N̄ back-substitution,
//! the regularization toward the estimate in force, and the eigenvalue floor.

use super::{Estimate, EstimateReport, System, MAX_COLS, MAX_FUNCS};
use nalgebra::{SMatrix, SVector};
use protocol::flags;

/// The stacked least squares min Σ_j ‖Φ x_j − b_j‖² over symmetric M̄, solved in its factorized
/// form (module docs). Returns the raw solution, or None with ILL_CONDITIONED / NON_FINITE_SOLVE
/// set when it must not be used; the report carries the condition estimate and the residual.
///
/// `weight` scales each joint's equations (1 for the plain least squares): joint j's residual
/// counts as ‖Φ x_j − b_j‖ / weight_j. With M̄ = S M̃ S, S = diag(weight), the weighted problem
/// has the same form, ‖(A S) M̃ − D S⁻¹‖ over symmetric M̃, so the same entry-wise SVD solves it.
pub fn solve<const N: usize>(
    sys: &System<N>,
    max_cond: f64,
    weight: &[f64; N],
) -> (Option<Estimate<N>>, EstimateReport) {
    solve_given(sys, max_cond, weight, None)
}

/// [`solve`], and where the window does not determine M̄ (its columns' condition above
/// `max_cond`) but does determine N̄ (the ∫g, ∫g·s columns are well conditioned, as they are in
/// every window), N̄ given `m_in_force`: the least squares in N̄ alone with M̄ held, flagged
/// `M_HELD` instead of `ILL_CONDITIONED`. The N̄ block comes first in the QR, so its part of R
/// and of Qᵀb are exact whatever the later columns are: N̄_j = R_NN⁻¹((Qᵀb_j)_N − R_Nq M̄_j).
/// An estimator that learns more must not do worse than one that learns less: a window whose
/// motion is too smooth to tell M̄ from N̄ still tells the torque the arm needs.
pub fn solve_given<const N: usize>(
    sys: &System<N>,
    max_cond: f64,
    weight: &[f64; N],
    m_in_force: Option<&SMatrix<f64, N, N>>,
) -> (Option<Estimate<N>>, EstimateReport) {
    solve_toward(sys, max_cond, weight, m_in_force, 0.0)
}

/// [`solve_given`], with M̄ drawn toward `m_in_force` in the directions the window determines
/// poorly: the least squares min ‖A M̄ − D‖² + μ‖M̄ − M̄_prev‖² (in the weighted form), with
/// μ = (`m_reg`·σ_max(A))². In A's singular basis that is entry-wise: a direction pair whose
/// σ_i² + σ_j² is well above 2μ follows the data, one well below keeps the previous estimate, so
/// the window's well-excited directions are learned and the others are not overwritten by
/// noise or model error. `m_reg = 0` is the plain least squares.
pub fn solve_toward<const N: usize>(
    sys: &System<N>,
    max_cond: f64,
    weight: &[f64; N],
    m_in_force: Option<&SMatrix<f64, N, N>>,
    m_reg: f64,
) -> (Option<Estimate<N>>, EstimateReport) {
    let mut rep = EstimateReport::default();
    let (f, c) = (sys.rows, N + 2);
    if N == 0 || c > MAX_COLS || f < c || f > MAX_FUNCS {
        rep.flags |= flags::ILL_CONDITIONED;
        rep.cond = f64::INFINITY;
        return (None, rep);
    }
    let mut a = sys.phi;
    let mut b = sys.b;
    let b_norm2: f64 = b.iter().flat_map(|col| &col[..f]).map(|v| v * v).sum();
    let finite = a[..c]
        .iter()
        .all(|col| col[..f].iter().all(|v| v.is_finite()));
    if !(finite && b_norm2.is_finite()) {
        rep.flags |= flags::NON_FINITE_SOLVE;
        return (None, rep);
    }
    let scale = scale_columns(&mut a, f, c);
    let rdiag = householder_qr(&mut a, &mut b, f, c);
    let (mut dmax, mut dmin) = (0.0f64, f64::INFINITY);
    for d in &rdiag[..c] {
        dmax = dmax.max(d.abs());
        dmin = dmin.min(d.abs());
    }
    rep.cond = if dmin > 0.0 {
        dmax / dmin
    } else {
        f64::INFINITY
    };
    rep.m_rank = m_rank::<N>(&a, &rdiag, rep.cond, max_cond);
    // The N̄ block alone: its two columns' condition.
    let (n_hi, n_lo) = (
        rdiag[0].abs().max(rdiag[1].abs()),
        rdiag[0].abs().min(rdiag[1].abs()),
    );
    let n_ok = n_lo > 0.0 && n_hi / n_lo <= max_cond;
    let held = match m_in_force {
        Some(m) if n_ok && m.iter().all(|v| v.is_finite()) => Some(*m),
        _ => None,
    };
    if !(rep.cond <= max_cond) && held.is_none() {
        rep.flags |= flags::ILL_CONDITIONED;
        return (None, rep);
    }
    // R of the unscaled Φ (column k times its scale), i ≤ k.
    let r = |i: usize, k: usize| (if i == k { rdiag[k] } else { a[k][i] }) * scale[k];
    let tail2: f64 = b.iter().flat_map(|col| &col[c..f]).map(|v| v * v).sum();
    let mut am = SMatrix::<f64, N, N>::zeros();
    let mut d = SMatrix::<f64, N, N>::zeros();
    for i in 0..N {
        for l in i..N {
            am[(i, l)] = r(2 + i, 2 + l);
        }
        for j in 0..N {
            d[(i, j)] = b[j][2 + i];
        }
    }
    let sw = SMatrix::<f64, N, N>::from_diagonal(&SVector::from(*weight));
    let sw_inv = SMatrix::<f64, N, N>::from_diagonal(&SVector::from(weight.map(|w| 1.0 / w)));
    let prior = match held {
        Some(m) if m_reg > 0.0 => Some((sw_inv * m * sw_inv, m_reg)),
        _ => None,
    };
    let solved = if rep.cond <= max_cond {
        symmetric_ls_toward(
            &(am * sw),
            &(d * sw_inv),
            prior.as_ref().map(|(p, r)| (p, *r)),
        )
        .map(|mt| {
            let m = sw * mt * sw;
            (m + m.transpose()) * 0.5
        })
    } else {
        None
    };
    let m = match (solved, held) {
        (Some(m), _) => m,
        (None, Some(m)) => {
            rep.flags |= flags::M_HELD;
            m
        }
        (None, None) => {
            rep.flags |= flags::ILL_CONDITIONED;
            return (None, rep);
        }
    };
    let red2 = (am * m - d).norm_squared();
    let est = with_n(m, &b, &r);
    rep.residual = if b_norm2 > 0.0 {
        ((tail2 + red2) / b_norm2).sqrt()
    } else {
        0.0
    };
    let ok = est
        .m
        .iter()
        .chain(&est.n0)
        .chain(&est.n1)
        .all(|v| v.is_finite());
    if !(ok && rep.residual.is_finite()) {
        rep.flags |= flags::NON_FINITE_SOLVE;
        return (None, rep);
    }
    (Some(est), rep)
}

/// Scales each of the first `c` columns of `a` (rows `..f`) to unit norm; returns the scales
/// (1 for a zero or non-finite column).
fn scale_columns(a: &mut [[f64; MAX_FUNCS]; MAX_COLS], f: usize, c: usize) -> [f64; MAX_COLS] {
    let mut scale = [1.0f64; MAX_COLS];
    for k in 0..c {
        let n = a[k][..f].iter().map(|v| v * v).sum::<f64>().sqrt();
        if n > 0.0 && n.is_finite() {
            scale[k] = n;
            a[k][..f].iter_mut().for_each(|v| *v /= n);
        }
    }
    scale
}

/// Householder QR in place, applied to the right-hand sides `b` too: column k of `a` below the
/// diagonal becomes its reflector v, R above the diagonal is left in a[k][..k], and the
/// diagonal of R is returned apart.
fn householder_qr<const N: usize>(
    a: &mut [[f64; MAX_FUNCS]; MAX_COLS],
    b: &mut [[f64; MAX_FUNCS]; N],
    f: usize,
    c: usize,
) -> [f64; MAX_COLS] {
    let mut rdiag = [0.0f64; MAX_COLS];
    for k in 0..c {
        let nrm = a[k][k..f].iter().map(|v| v * v).sum::<f64>().sqrt();
        if nrm == 0.0 {
            continue;
        }
        let alpha = if a[k][k] > 0.0 { -nrm } else { nrm };
        a[k][k] -= alpha;
        let vtv: f64 = a[k][k..f].iter().map(|v| v * v).sum();
        let (head, tail) = a.split_at_mut(k + 1);
        let v = &head[k][k..f];
        for col in tail[..c - k - 1].iter_mut().chain(b.iter_mut()) {
            let s: f64 = v.iter().zip(&col[k..f]).map(|(x, y)| x * y).sum();
            let g = 2.0 * s / vtv;
            col[k..f].iter_mut().zip(v).for_each(|(y, x)| *y -= g * x);
        }
        rdiag[k] = alpha;
    }
    rdiag
}

/// The directions of M̄ the window determines: all N when the whole window is accepted
/// (`cond` ≤ `max_cond`), else the numerical rank, at max_cond, of the column-scaled q block
/// of R (what the q columns hold beyond the ∫g, ∫g·s columns). Its SVD is paid only on the
/// cycles that skip the full solve's.
fn m_rank<const N: usize>(
    a: &[[f64; MAX_FUNCS]; MAX_COLS],
    rdiag: &[f64; MAX_COLS],
    cond: f64,
    max_cond: f64,
) -> u32 {
    if cond <= max_cond {
        return N as u32;
    }
    let mut qs = SMatrix::<f64, N, N>::zeros();
    for l in 0..N {
        for i in 0..l {
            qs[(i, l)] = a[2 + l][2 + i];
        }
        qs[(l, l)] = rdiag[2 + l];
    }
    numerical_rank(&qs, max_cond).min(N as u32 - 1)
}

/// The estimate with M̄ = `m` and the N̄0, N̄1 that the two N̄ rows of R (`r(i, k)`, the
/// unscaled R) and the transformed right-hand sides `b` give with it, by back substitution.
fn with_n<const N: usize>(
    m: SMatrix<f64, N, N>,
    b: &[[f64; MAX_FUNCS]; N],
    r: &impl Fn(usize, usize) -> f64,
) -> Estimate<N> {
    let mut est = Estimate {
        m,
        n0: SVector::zeros(),
        n1: SVector::zeros(),
    };
    for j in 0..N {
        let (mut y0, mut y1) = (b[j][0], b[j][1]);
        for l in 0..N {
            y0 -= r(0, 2 + l) * m[(l, j)];
            y1 -= r(1, 2 + l) * m[(l, j)];
        }
        est.n1[j] = y1 / r(1, 1);
        est.n0[j] = (y0 - r(0, 1) * est.n1[j]) / r(0, 0);
    }
    est
}

/// The SVD A = U Σ Vᵀ of a square matrix by one-sided Jacobi (A V = U Σ: pairs of columns rotated
/// until orthogonal), as (U, σ, V), U's columns unit (a zero column of U for a zero σ), σ in no
/// particular order. Allocation-free.
fn jacobi_svd<const N: usize>(
    a: &SMatrix<f64, N, N>,
) -> (SMatrix<f64, N, N>, [f64; N], SMatrix<f64, N, N>) {
    let mut u = *a;
    let mut v = SMatrix::<f64, N, N>::identity();
    for _sweep in 0..64 {
        let mut rotated = false;
        for p in 0..N {
            for q in p + 1..N {
                let (mut al, mut be, mut ga) = (0.0f64, 0.0f64, 0.0f64);
                for k in 0..N {
                    al += u[(k, p)] * u[(k, p)];
                    be += u[(k, q)] * u[(k, q)];
                    ga += u[(k, p)] * u[(k, q)];
                }
                if ga == 0.0 || ga.abs() <= 1e-15 * (al * be).sqrt() {
                    continue;
                }
                rotated = true;
                let zeta = (be - al) / (2.0 * ga);
                let t = if zeta.abs() > 1e150 {
                    0.5 / zeta
                } else {
                    zeta.signum() / (zeta.abs() + (1.0 + zeta * zeta).sqrt())
                };
                let cs = 1.0 / (1.0 + t * t).sqrt();
                let sn = cs * t;
                for mtx in [&mut u, &mut v] {
                    for k in 0..N {
                        let (x, y) = (mtx[(k, p)], mtx[(k, q)]);
                        mtx[(k, p)] = cs * x - sn * y;
                        mtx[(k, q)] = sn * x + cs * y;
                    }
                }
            }
        }
        if !rotated {
            break;
        }
    }
    let mut sigma = [0.0f64; N];
    for p in 0..N {
        let s = u.column(p).norm();
        sigma[p] = s;
        if s > 0.0 {
            u.column_mut(p).unscale_mut(s);
        }
    }
    (u, sigma, v)
}

/// How many of the square `a`'s singular values are at least its largest / `max_cond` (0 for
/// a zero or non-finite matrix): its numerical rank at the condition the solve accepts.
pub fn numerical_rank<const N: usize>(a: &SMatrix<f64, N, N>, max_cond: f64) -> u32 {
    if !a.iter().all(|x| x.is_finite()) {
        return 0;
    }
    let (_, sigma, _) = jacobi_svd(a);
    let s_max = sigma.iter().copied().fold(0.0f64, f64::max);
    if !(s_max > 0.0) {
        return 0;
    }
    sigma.iter().filter(|s| **s * max_cond >= s_max).count() as u32
}

/// min ‖A M − D‖_F over symmetric M, for square A: by the SVD A = U Σ Vᵀ (one-sided Jacobi:
/// A V = U Σ, pairs of columns rotated until orthogonal), M̃ = Vᵀ M V solves the problem
/// entry-wise, M̃_ij = (σ_i E_ij + σ_j E_ji) / (σ_i² + σ_j²) with E = Uᵀ D V. None if some
/// σ_i² + σ_j² is zero (M not determined) or the result is not finite.
pub fn symmetric_ls<const N: usize>(
    a: &SMatrix<f64, N, N>,
    d: &SMatrix<f64, N, N>,
) -> Option<SMatrix<f64, N, N>> {
    symmetric_ls_toward(a, d, None)
}

/// [`symmetric_ls`] plus μ‖M − P‖² with μ = (rel·σ_max)², for a symmetric prior `P` given as
/// (P, rel): M̃_ij = (σ_i E_ij + σ_j E_ji + 2μ P̃_ij) / (σ_i² + σ_j² + 2μ), P̃ = Vᵀ P V.
pub fn symmetric_ls_toward<const N: usize>(
    a: &SMatrix<f64, N, N>,
    d: &SMatrix<f64, N, N>,
    prior: Option<(&SMatrix<f64, N, N>, f64)>,
) -> Option<SMatrix<f64, N, N>> {
    let (u, sigma, v) = jacobi_svd(a);
    let e = u.transpose() * d * v;
    let s_max = sigma.iter().copied().fold(0.0f64, f64::max);
    let (mu2, pt) = match prior {
        Some((p, rel)) if rel > 0.0 && rel.is_finite() => {
            let mu = rel * s_max;
            (2.0 * mu * mu, v.transpose() * p * v)
        }
        _ => (0.0, SMatrix::<f64, N, N>::zeros()),
    };
    let mut mt = SMatrix::<f64, N, N>::zeros();
    for i in 0..N {
        for j in i..N {
            let den = sigma[i] * sigma[i] + sigma[j] * sigma[j] + mu2;
            if !(den > 0.0) {
                return None;
            }
            let x = (sigma[i] * e[(i, j)] + sigma[j] * e[(j, i)] + mu2 * pt[(i, j)]) / den;
            mt[(i, j)] = x;
            mt[(j, i)] = x;
        }
    }
    let m = v * mt * v.transpose();
    let m = (m + m.transpose()) * 0.5;
    m.iter().all(|x| x.is_finite()).then_some(m)
}

/// Keeps the symmetric `m` positive definite with smallest eigenvalue at least `floor`; true if
/// it had to change it.
///
/// A Cholesky factorization of M − floor·I succeeds iff every eigenvalue exceeds the floor: the
/// cheap check that passes on almost every cycle. When it fails, λ_min is found by bisection on
/// the same Cholesky test (to 1e-9 relative) and the spectrum is shifted, M ← M + (floor − λ_min)·I,
/// which keeps the eigenvectors and lifts λ_min exactly to the floor. (A full symmetric
/// eigendecomposition would clip only the small eigenvalues, but nalgebra's cannot be written for
/// a const-generic N; the shift differs from the clip only in the large eigenvalues, by at most
/// floor − λ_min.)
pub fn floor_eigenvalues<const N: usize>(m: &mut SMatrix<f64, N, N>, floor: f64) -> bool {
    let eye = SMatrix::<f64, N, N>::identity();
    if (*m - eye * floor).cholesky().is_some() {
        return false;
    }
    if !m.iter().all(|v| v.is_finite()) {
        *m = eye;
        return true;
    }
    // λ_min ∈ [lo, hi]: hi = min diagonal entry (Rayleigh quotient), lo = hi − ‖M‖_F (Weyl).
    let hi0 = (0..N).map(|i| m[(i, i)]).fold(f64::INFINITY, f64::min);
    let (mut lo, mut hi) = (hi0 - m.norm() - 1.0, hi0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if (*m - eye * mid).cholesky().is_some() {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo <= 1e-9 * (1.0 + hi.abs()) {
            break;
        }
    }
    *m += eye * (floor - lo);
    true
}
