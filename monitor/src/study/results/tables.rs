//! The study's tables: the main table of RESULTS.md, Fig. 2's, and the error split's.

use super::*;

/// Mean and worst of a figure over seeds (worst = max; NaN/∞ count as worst).
pub(crate) fn mean_worst(v: impl Iterator<Item = f64>) -> (f64, f64) {
    let v: Vec<f64> = v.collect();
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let worst = v.iter().copied().fold(0.0f64, |a, b| {
        if b.is_finite() {
            a.max(b)
        } else {
            f64::INFINITY
        }
    });
    (v.iter().sum::<f64>() / v.len() as f64, worst)
}

pub(crate) fn f(x: f64) -> String {
    if !x.is_finite() {
        "∞".into()
    } else if x >= 100.0 {
        format!("{x:.0}")
    } else if x >= 0.1 {
        format!("{x:.3}")
    } else {
        format!("{x:.4}")
    }
}

pub(crate) fn opt_s(v: &[Option<f64>]) -> String {
    let got: Vec<f64> = v.iter().flatten().copied().collect();
    if got.is_empty() {
        return "—".into();
    }
    let misses = v.len() - got.len();
    let mean = got.iter().sum::<f64>() / got.len() as f64;
    if misses > 0 {
        format!("{mean:.2} s ({misses} never)")
    } else {
        format!("{mean:.2} s")
    }
}

/// The markdown table of all runs, grouped by scenario × noise × variant.
pub fn table(results: &[RunResult]) -> String {
    let mut o = String::new();
    let _ = writeln!(o, "| scenario | noise | controller | max \\|e\\| mean / worst (rad) | RMS e mean / worst (rad) | M̄ rel. err (RMS) | M̄11 50 % / 90 % after each step | cond median / max | µs per lockstep cycle | diverged | paper |");
    let _ = writeln!(o, "|---|---|---|---|---|---|---|---|---|---|---|");
    let mut keys: Vec<(String, &str, &str)> = Vec::new();
    for r in results {
        let k = (r.scenario.clone(), r.noise, r.variant);
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    for (sc, noise, var) in keys {
        let rs: Vec<&RunResult> = results
            .iter()
            .filter(|r| r.scenario == sc && r.noise == noise && r.variant == var)
            .collect();
        let (mx, mxw) = mean_worst(rs.iter().map(|r| r.summary.overall.worst_max()));
        let (rms, rmsw) = mean_worst(rs.iter().map(|r| r.summary.overall.worst_rms()));
        let (me, _) = mean_worst(rs.iter().map(|r| r.summary.m_rel_err_rms));
        let steps = rs.first().map(|r| r.summary.changes.len()).unwrap_or(0);
        let rise: Vec<String> = (0..steps)
            .map(|i| {
                let t50: Vec<Option<f64>> = rs
                    .iter()
                    .map(|r| r.summary.changes.get(i).and_then(|c| c.m11_t50_s))
                    .collect();
                let t90: Vec<Option<f64>> = rs
                    .iter()
                    .map(|r| r.summary.changes.get(i).and_then(|c| c.m11_t90_s))
                    .collect();
                format!("{} / {}", opt_s(&t50), opt_s(&t90))
            })
            .collect();
        let (cm, _) = mean_worst(rs.iter().map(|r| r.cond_median));
        let (_, cw) = mean_worst(rs.iter().map(|r| r.cond_max));
        let (us, _) = mean_worst(rs.iter().map(|r| r.us_per_cycle));
        let div = rs.iter().filter(|r| r.summary.diverged).count();
        let diverged = if div > 0 {
            format!("**{div} of {}**", rs.len())
        } else {
            format!("0 of {}", rs.len())
        };
        let cond = if var == "pid" || var == "computed-torque" {
            "—".into()
        } else {
            format!("{:.1e} / {:.1e}", cm, cw)
        };
        let _ = writeln!(
            o,
            "| {sc} | {noise} | {var} | {} / {} | {} / {} | {} | {} | {cond} | {us:.1} | {diverged} | {} |",
            f(mx),
            f(mxw),
            f(rms),
            f(rmsw),
            if var == "pid" { "—".into() } else { f(me) },
            if rise.is_empty() { "—".into() } else { rise.join("; ") },
            paper_claim(&sc, noise)
        );
    }
    o
}

/// −3 dB band and attenuation above 150 Hz of the second-derivative weights (Fig. 2), from the
/// magnitude sampled every 0.25 Hz.
pub fn fig2_table(ts: f64, window: usize, l: f64) -> Vec<(String, f64, f64, f64, f64)> {
    use controller::mf::Weights;
    let labels = [
        "SMF sin^ℓ",
        "PMF t^ℓ (T−t)^ℓ",
        "FMF (K = 2, α = 0.1)",
        "HMF (K = 2)",
    ];
    let fams = controller::mf::fig2_families(l);
    let mut out = Vec::new();
    for ((_, fam), name) in fams.into_iter().zip(labels) {
        let w = Weights::new(fam, window, ts);
        let pts: Vec<(f64, f64)> = (0..=2000)
            .map(|i| {
                (
                    i as f64 * 0.25,
                    20.0 * w.magnitude(i as f64 * 0.25, ts).max(1e-300).log10(),
                )
            })
            .collect();
        let (f_peak, peak) =
            pts.iter().copied().fold(
                (0.0, f64::NEG_INFINITY),
                |a, p| if p.1 > a.1 { p } else { a },
            );
        let lo = pts
            .iter()
            .find(|p| p.1 >= peak - 3.0)
            .map(|p| p.0)
            .unwrap_or(0.0);
        let hi = pts
            .iter()
            .rev()
            .find(|p| p.1 >= peak - 3.0)
            .map(|p| p.0)
            .unwrap_or(0.0);
        let above = pts
            .iter()
            .filter(|p| p.0 > 150.0)
            .map(|p| p.1)
            .fold(f64::NEG_INFINITY, f64::max);
        out.push((name.to_string(), f_peak, lo, hi, peak - above));
    }
    out
}

/// What the split says, derived from its rows: per noise, which stage is the largest share of
/// the paper's error in how many scenarios.
pub fn split_text(rows: &[SplitRow]) -> String {
    let mut o = String::new();
    for noise in ["hp30", "w30"] {
        let mf: Vec<&SplitRow> = rows
            .iter()
            .filter(|r| r.noise == noise && r.variant == "mf")
            .collect();
        if mf.is_empty() {
            continue;
        }
        let count = |pred: &dyn Fn(&SplitRow) -> bool| mf.iter().filter(|r| pred(r)).count();
        let est = count(&|r| {
            r.estimator_only.0 - r.bias.0 >= r.bias.0.max(r.full.0 - r.estimator_only.0)
        });
        let loop_ =
            count(&|r| r.full.0 - r.estimator_only.0 > r.bias.0.max(r.estimator_only.0 - r.bias.0));
        let _ = writeln!(
            o,
            "\n- {noise}, the paper's scheme (`mf`): the noise's effect on the estimate is the largest share in {est} of {n} scenarios, the feedback through the law in {loop_}, the window bias in {}.",
            mf.len() - est - loop_,
            n = mf.len()
        );
    }
    o
}

/// The controllers whose error is split in the diagnosis.
pub const SPLIT_VARIANTS: [&str; 3] = ["mf", "mf-v", "mf-lp"];

/// One row of the error split: means over seeds of the worst joint's max |e| and RMS e.
#[derive(Debug, Clone, PartialEq)]
pub struct SplitRow {
    pub scenario: String,
    pub noise: &'static str,
    pub variant: &'static str,
    /// (max, RMS) without noise: the window's own bias.
    pub bias: (f64, f64),
    /// With the noise reaching the estimator only (the law's e from the true q).
    pub estimator_only: (f64, f64),
    /// With the noise everywhere (what a controller gets).
    pub full: (f64, f64),
}

pub(crate) fn mean_max_rms<'a>(rs: impl Iterator<Item = &'a RunResult>) -> (f64, f64) {
    let v: Vec<(f64, f64)> = rs
        .map(|r| (r.summary.overall.worst_max(), r.summary.overall.worst_rms()))
        .collect();
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = v.len() as f64;
    (
        v.iter().map(|p| p.0).sum::<f64>() / n,
        v.iter().map(|p| p.1).sum::<f64>() / n,
    )
}

/// The split rows from the study's runs (`results`: the full noisy runs), the runs with the
/// noise reaching the estimator only (`est_only`) and the noise-free runs with the same window
/// (`bias`).
pub fn split_rows(
    results: &[RunResult],
    est_only: &[RunResult],
    bias: &[RunResult],
) -> Vec<SplitRow> {
    let mut rows = Vec::new();
    let mut scen: Vec<String> = Vec::new();
    for r in results {
        if !scen.contains(&r.scenario) {
            scen.push(r.scenario.clone());
        }
    }
    for sc in &scen {
        for noise in ["hp30", "w30"] {
            for v in SPLIT_VARIANTS {
                let pick = |set: &[RunResult], n: &str| {
                    mean_max_rms(
                        set.iter()
                            .filter(|r| &r.scenario == sc && r.noise == n && r.variant == v),
                    )
                };
                let full = pick(results, noise);
                if full.0.is_nan() {
                    continue;
                }
                rows.push(SplitRow {
                    scenario: sc.clone(),
                    noise,
                    variant: v,
                    bias: pick(bias, "none"),
                    estimator_only: pick(est_only, noise),
                    full,
                });
            }
        }
    }
    rows
}

/// The split as a markdown table: each stage's figure and what it adds to the one before.
pub fn split_table(rows: &[SplitRow]) -> String {
    let mut o = String::new();
    let _ = writeln!(o, "| scenario | noise | controller | window bias: no noise | + noise in the estimate (law sees true q) | + noise fed back through the law (full) | largest share |");
    let _ = writeln!(o, "|---|---|---|---|---|---|---|");
    let cell = |(m, r): (f64, f64)| format!("{} ({})", f(m), f(r));
    let delta = |a: f64, b: f64| {
        let d = b - a;
        if d >= 0.0 {
            format!("+{}", f(d))
        } else {
            format!("−{}", f(-d))
        }
    };
    for r in rows {
        let parts = [
            ("bias", r.bias.0),
            ("noise in the estimate", r.estimator_only.0 - r.bias.0),
            ("closed loop", r.full.0 - r.estimator_only.0),
        ];
        let largest = parts
            .iter()
            .fold(parts[0], |a, b| if b.1 > a.1 { *b } else { a })
            .0;
        let _ = writeln!(
            o,
            "| {} | {} | {} | {} | {} [{}] | {} [{}] | {largest} |",
            r.scenario,
            r.noise,
            r.variant,
            cell(r.bias),
            cell(r.estimator_only),
            delta(r.bias.0, r.estimator_only.0),
            cell(r.full),
            delta(r.estimator_only.0, r.full.0),
        );
    }
    o
}
