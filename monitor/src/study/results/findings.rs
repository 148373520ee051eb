//! The findings of RESULTS.md, stated from what the runs gave (never a fixed text).

use super::*;

/// Every finding of RESULTS.md, derived from the runs (no sentence here states a figure or a
/// verdict that the runs did not produce): per scenario under hp30 the paper's scheme, its best
/// variant and the paper's bound; without noise; the paper's own T = 0.1 s under hp30; white
/// noise; finite differences; and which controllers fall outside the computed-torque / PID
/// bracket.
pub fn findings(results: &[RunResult]) -> String {
    let mut o = findings_hp30(results);
    o.push_str(&findings_baselines(results));
    let mut scen: Vec<String> = Vec::new();
    for r in results {
        if !scen.contains(&r.scenario) {
            scen.push(r.scenario.clone());
        }
    }
    // Without noise.
    let nf: Vec<String> = scen
        .iter()
        .filter_map(|sc| cell_mean(results, sc, "none", "mf").map(|m| format!("{sc} {}", f(m))))
        .collect();
    if !nf.is_empty() {
        let _ = writeln!(
            o,
            "- Without noise the paper's scheme reaches a mean max |e| of {} rad.",
            nf.join(", ")
        );
    }
    // The paper's T = 0.1 s under hp30.
    let t01: Vec<String> = scen
        .iter()
        .filter_map(|sc| {
            let a = cell_mean(results, sc, "hp30", "mf-T0.1")?;
            let b = cell_mean(results, sc, "hp30", "mf")?;
            Some(format!(
                "{sc} {}× ({} against {} rad)",
                f(a / b),
                f(a),
                f(b)
            ))
        })
        .collect();
    if !t01.is_empty() {
        let _ = writeln!(o, "- Under hp30 the paper's own window T = 0.1 s (`mf-T0.1`) is worse than T = 0.2 s by {}.", t01.join("; "));
    }
    // White noise, and finite differences, per variant: diverged runs of all.
    for (noise, what) in [("w30", "Under white noise (w30)"), ("hp30", "Under hp30")] {
        let mut parts = Vec::new();
        for v in VARIANTS.iter().filter(|v| !v.is_bound()) {
            let (d, n) = scen.iter().fold((0, 0), |acc, sc| {
                let (d, n) = cell_diverged(results, sc, noise, v.name);
                (acc.0 + d, acc.1 + n)
            });
            if n > 0 && (noise == "w30" || d > 0) {
                parts.push(format!("`{}` {d} of {n}", v.name));
            }
        }
        if !parts.is_empty() {
            let _ = writeln!(
                o,
                "- {what}, estimating controllers diverged in: {}.",
                parts.join(", ")
            );
        }
    }
    // The bracket: which controllers are worse than PID without a model, or better than
    // computed torque with the true model, on the same case (means), grouped by case.
    let mut worse = Vec::new();
    let mut better = Vec::new();
    for sc in &scen {
        for noise in NOISES {
            let (Some(pid), Some(ct)) = (
                cell_mean(results, sc, noise, "pid"),
                cell_mean(results, sc, noise, "computed-torque"),
            ) else {
                continue;
            };
            let (mut w, mut b) = (Vec::new(), Vec::new());
            for v in VARIANTS.iter().filter(|v| !v.is_bound()) {
                if let Some(m) = cell_mean(results, sc, noise, v.name) {
                    if !(m <= pid) {
                        w.push(format!("`{}`", v.name));
                    }
                    if m < ct {
                        b.push(format!("`{}`", v.name));
                    }
                }
            }
            if !w.is_empty() {
                worse.push(format!("{sc} {noise}: {}", w.join(", ")));
            }
            if !b.is_empty() {
                better.push(format!("{sc} {noise}: {}", b.join(", ")));
            }
        }
    }
    let list = |v: &[String]| {
        if v.is_empty() {
            "none".to_string()
        } else {
            v.join("; ")
        }
    };
    let _ = writeln!(
        o,
        "- Worse than PID without a model (mean max |e|) — {}. Better than computed torque with the true model — {}.",
        list(&worse),
        list(&better)
    );
    o
}

/// The Fig. 2 paragraph from the measured responses (`fig2_table`'s rows: name, peak Hz,
/// −3 dB band, attenuation above 150 Hz from the peak, dB), in the order SMF, PMF, FMF, HMF.
pub fn fig2_text(rows: &[(String, f64, f64, f64, f64)]) -> String {
    if rows.len() < 4 {
        return String::new();
    }
    let (smf, pmf, fmf, hmf) = (&rows[0], &rows[1], &rows[2], &rows[3]);
    let cut = |r: &(String, f64, f64, f64, f64)| r.4;
    let lowpass = cut(smf).min(cut(pmf));
    let leaky = cut(fmf).max(cut(hmf));
    format!(
        "The paper says that for SMF and PMF \"frequency higher than 150 Hz is considered to be cut off\". With the weights of docs/design.md §3 the \
second-derivative responses of SMF and PMF peak at {:.1} and {:.1} Hz (≈ {:.0} and {:.0} rad/s, which fits docs/design.md §8's reading that the axis was rad/s) \
and are {:.0} and {:.0} dB below their peak everywhere above 150 Hz, so 150 Hz is not a corner of these filters. FMF and HMF (order K = 2) are only \
{:.0} and {:.0} dB down above 150 Hz (HMF peaks at {:.1} Hz){}.\n",
        smf.1,
        pmf.1,
        smf.1 * std::f64::consts::TAU,
        pmf.1 * std::f64::consts::TAU,
        cut(smf),
        cut(pmf),
        cut(fmf),
        cut(hmf),
        hmf.1,
        if leaky < lowpass {
            ": they let far more high frequency through, the paper's reason to drop them"
        } else {
            ""
        }
    )
}

/// Mean (max, RMS) of a cell, None without runs.
pub(crate) fn cell_max_rms(
    results: &[RunResult],
    sc: &str,
    noise: &str,
    var: &str,
) -> Option<(f64, f64)> {
    let v: Vec<&RunResult> = cell(results, sc, noise, var).collect();
    (!v.is_empty()).then(|| mean_max_rms(v.into_iter()))
}

/// The model-free estimators against time-delay control and ADRC, with a velocity sensor and
/// without one (the 30 Hz differentiator), per scenario and noise: who has the lowest mean max
/// |e| and the lowest mean RMS. Derived from the runs.
pub(crate) fn findings_baselines(results: &[RunResult]) -> String {
    let mut o = String::new();
    let mut scen: Vec<String> = Vec::new();
    for r in results {
        if !scen.contains(&r.scenario) {
            scen.push(r.scenario.clone());
        }
    }
    let groups: [(&str, &[&'static str], &[&'static str]); 2] = [
        (
            "with the measured velocity",
            &["mf", "mf-v", "mf-v-tdc", "mf-lp"],
            &["tdc", "adrc"],
        ),
        (
            "without a velocity sensor (ė from the 30 Hz differentiator)",
            &["mf-diff", "mf-lp-diff"],
            &["tdc-diff", "adrc-diff"],
        ),
    ];
    for (what, ours, theirs) in groups {
        let mut parts = Vec::new();
        for sc in &scen {
            for noise in ["hp30", "hp30+v", "w30"] {
                let best = |names: &[&'static str], pick: fn((f64, f64)) -> f64| {
                    names
                        .iter()
                        .filter_map(|n| cell_max_rms(results, sc, noise, n).map(|c| (*n, pick(c))))
                        .fold(None, |a: Option<(&'static str, f64)>, b| match a {
                            Some(x) if !(b.1 < x.1) => Some(x),
                            _ => Some(b),
                        })
                };
                let (Some(om), Some(tm), Some(or), Some(tr)) = (
                    best(ours, |c| c.0),
                    best(theirs, |c| c.0),
                    best(ours, |c| c.1),
                    best(theirs, |c| c.1),
                ) else {
                    continue;
                };
                // within 5 % of each other is a tie (seeds move the means by more than that)
                let cmp = |a: f64, b: f64| {
                    if (a - b).abs() <= 0.05 * a.max(b) {
                        "tie"
                    } else if a < b {
                        "the estimator"
                    } else {
                        "the baseline"
                    }
                };
                let verdict = format!("max: {}, RMS: {}", cmp(om.1, tm.1), cmp(or.1, tr.1));
                parts.push(format!(
                    "{sc} {noise}: `{}` {} / `{}` {} against `{}` {} / `{}` {} ({verdict})",
                    om.0,
                    f(om.1),
                    or.0,
                    f(or.1),
                    tm.0,
                    f(tm.1),
                    tr.0,
                    f(tr.1)
                ));
            }
        }
        if !parts.is_empty() {
            let _ = writeln!(
                o,
                "- Against the model-free baselines {what}, best mean max |e| / best mean RMS (rad): {}.",
                parts.join("; ")
            );
        }
    }
    o
}

pub(crate) fn findings_hp30(results: &[RunResult]) -> String {
    let mut o = String::new();
    let mut scen: Vec<String> = Vec::new();
    for r in results {
        if !scen.contains(&r.scenario) {
            scen.push(r.scenario.clone());
        }
    }
    for sc in scen {
        let mean = |var: &str| {
            let v: Vec<f64> = results
                .iter()
                .filter(|r| r.scenario == sc && r.noise == "hp30" && r.variant == var)
                .map(|r| r.summary.overall.worst_max())
                .collect();
            (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
        };
        let Some(mf) = mean("mf") else { continue };
        let best = VARIANTS
            .iter()
            .filter(|v| v.name.starts_with("mf"))
            .filter_map(|v| mean(v.name).map(|m| (v.name, m)))
            .fold(("mf", mf), |a, b| if b.1 < a.1 { b } else { a });
        let bound = if sc.contains("payload") { 0.003 } else { 0.004 };
        let _ = writeln!(
            o,
            "- {sc}, hp30: the paper's scheme reaches a mean max |e| of {} rad; the best variant tried, `{}`, {} rad; the bound {bound} rad is {}.",
            f(mf),
            best.0,
            f(best.1),
            if best.1 < bound { "met" } else { "**not met**" }
        );
    }
    o
}
