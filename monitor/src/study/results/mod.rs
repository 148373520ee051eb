//! `monitor results`: the paper's three scenarios × noise × controllers × seeds in lockstep, and
//! the table of RESULTS.md with the paper's claims beside each row.

use crate::metrics::{tracking, TrackingSummary};
use crate::scenario::{prepare_parsed, Scenario};
use crate::signals::SignalRow;
use crate::study::lockstep::{self, NoisePath};
use controller::{ControllerConfig, Scheme};
use plant::config::NoiseConfig;
use scenario::ConfigError;
use std::fmt::Write as _;
use std::path::Path;

mod arms;
mod findings;
mod mujoco;
mod scale;
mod study;
mod switches;
mod tables;
pub use arms::*;
pub use findings::*;
pub use mujoco::*;
pub use scale::*;
pub use study::*;
pub use switches::*;
pub use tables::*;

/// Noise settings of the study.
/// `hp30+v`: hp30 on the measured velocity as well (the presets' q̇ is noise-free).
pub const NOISES: [&str; 4] = ["none", "hp30", "hp30+v", "w30"];

/// One controller variant of the study: a name, what it is, and its `[controller]` settings
/// (TOML, written over the scenario's law settings: scheme and its own settings, and any law
/// setting it changes). An mf or fd variant that gives no `window_s` takes the preset's: 0.1 s
/// without noise, 0.2 s with; an mf variant that gives no `regressor`, `m_reg` or `n_source`
/// has the paper's (`position`, 0, `window`).
#[derive(Debug, Clone, Copy)]
pub struct Variant {
    pub name: &'static str,
    pub what: &'static str,
    pub controller: &'static str,
    /// Also run without noise (variants that only tune for noise repeat mf there).
    pub noise_free_too: bool,
    /// The window, s, whatever `controller` says (the window sweep, the bias runs).
    pub window_s: Option<f64>,
}

impl Variant {
    /// The variant's settings over `base`'s law settings, for `noise`.
    pub fn config(&self, base: &ControllerConfig, noise: &str) -> Result<ControllerConfig, String> {
        let mut t: toml::Table =
            toml::from_str(self.controller).map_err(|e| format!("variant {}: {e}", self.name))?;
        let scheme = t
            .get("scheme")
            .and_then(|v| v.as_str())
            .unwrap_or("mf")
            .to_string();
        if let Some(w) = self.window_s {
            t.insert("window_s".into(), toml::Value::Float(w));
        } else if (scheme == "mf" || scheme == "fd") && !t.contains_key("window_s") {
            let w = if noise == "none" { 0.1 } else { 0.2 };
            t.insert("window_s".into(), toml::Value::Float(w));
        }
        // The study's mf variants are the paper's scheme and departures from it, named: the
        // paper's regressor unless a variant says otherwise (the shipped default is the
        // velocity form).
        if scheme == "mf" && !t.contains_key("regressor") {
            t.insert("regressor".into(), toml::Value::String("position".into()));
        }
        // Likewise the plain least squares, unless a variant regularizes M̄ itself, and the
        // window's N̄ (the shipped default is a time-delay N̄), unless a variant names another.
        if scheme == "mf" && !t.contains_key("m_reg") {
            t.insert("m_reg".into(), toml::Value::Float(0.0));
        }
        if scheme == "mf" && !t.contains_key("n_source") {
            let mut w = toml::Table::new();
            w.insert("source".into(), toml::Value::String("window".into()));
            t.insert("n_source".into(), toml::Value::Table(w));
        }
        let mut full = base.law_table();
        full.extend(t);
        ControllerConfig::from_table(full).map_err(|e| format!("variant {}: {e}", self.name))
    }

    /// The scheme it runs.
    pub fn kind(&self) -> Scheme {
        self.config(&ControllerConfig::default(), "none")
            .map(|c| c.kind())
            .unwrap_or(Scheme::Mf)
    }

    /// A baseline that brackets the adaptive schemes (pid below, computed torque above).
    pub fn is_bound(&self) -> bool {
        matches!(self.kind(), Scheme::Pid | Scheme::ComputedTorque)
    }
}

macro_rules! diff {
    () => {
        "velocity = { source = \"differentiator\", cutoff_hz = 30, zeta = 0.8 }"
    };
}
macro_rules! smooth_bank {
    () => {
        "bank = [ { family = \"sin\", l = [8, 9, 10, 11, 12, 13, 14, 15, 16] }, { family = \"poly\", ab = [[6, 6], [6, 8], [8, 6], [6, 10], [10, 6], [8, 8]] } ]"
    };
}

macro_rules! v {
    ($name:expr, $free:expr, $what:expr, $($line:expr),* $(,)?) => {
        Variant { name: $name, what: $what, noise_free_too: $free, controller: concat!($($line, "\n"),*), window_s: None }
    };
}

// tdc's constant M̄ = diag(3, 0.2): just below the arm's smallest inertias (M11 ≥ 3.3,
// M22 = 0.25 kg·m²), the textbook choice (‖I − M⁻¹M̄‖ < 1); picked as the best of (0.5, 0.05),
// (1, 0.1), (2, 0.2), (3, 0.2) × N̄ filter none / 30 / 100 Hz on paper-payload hp30, 3 seeds (no
// filter was best). adrc's M̄ = diag(6, 0.35) and bandwidth 100 rad/s: the best of M̄ ∈ (1, 0.1),
// (3, 0.2), (4, 0.3), (6, 0.35), (8, 0.4) × ω_o ∈ 50, 100, 150, 200, 300 rad/s on paper-payload
// hp30, 3 seeds, by mean max |e| (`cargo run --release -p monitor --example explore`); the same
// grid picked it with the differentiator's velocity too.

/// The controllers compared.
pub const VARIANTS: [Variant; 23] = [
    v!("mf", true, "the paper's scheme, default bank, T = 0.1 s (no noise) / 0.2 s (noise)", ""),
    v!("mf-v", true, "beyond the paper: the M̄ columns from the measured velocity (−∫g′q̇ instead of ∫g″q), T = 0.05 s; needs a velocity sensor (the presets' q̇ is noise-free)", "window_s = 0.05", "regressor = \"velocity\""),
    v!("mf-v-reg", true, "mf-v with M̄ drawn toward the estimate in force where the window determines it poorly (m_reg = 0.01; not the default, see controller/src/scheme/mf.rs)", "window_s = 0.05", "regressor = \"velocity\"", "m_reg = 0.01"),
    v!("mf-v-tdc", true, "mf-v's M̄, with N̄ by time-delay estimation (N̄ = τ_{k−1} − M̄ q̈_{k−1}, q̈ from the measured velocity) instead of the window's N̄0 + N̄1·T", "window_s = 0.05", "regressor = \"velocity\"", "n_source = { source = \"tdc\" }"),
    v!("mf-v-tde", true, "mf-v with the shipped default N̄: the window's for 1 s, then time-delay estimation low-passed at 40 Hz with the estimated M̄ times the factor its found scale sets (m_factor = \"auto\"; controller/src/scheme/mf.rs, NSource::DEFAULT)", "window_s = 0.05", "regressor = \"velocity\"", "n_source = { source = \"tdc\", filter_hz = 40, after_s = 1.0, m_factor = \"auto\" }"),
    v!("mf-v-fast", false, "tried: mf-v with a 2.5× looser M̄ step bound (0.05 per cycle): faster re-estimation after a payload step", "window_s = 0.05", "regressor = \"velocity\"", "step_bound = { m = 0.05 }"),
    v!("mf-lp", true, "beyond the paper, position only: q and τ through the same 15 Hz 4th-order Butterworth before the window, T = 0.1 s", "window_s = 0.1", "prefilter = { cutoff_hz = 15, order = 4 }"),
    v!("mf-lp-diff", true, "mf-lp with ė from the 30 Hz differentiator (no velocity sensor at all)", "window_s = 0.1", "prefilter = { cutoff_hz = 15, order = 4 }", diff!()),
    v!("tdc", true, "baseline: time-delay control (Youcef-Toumi and Ito 1990), M̄ = diag(3, 0.2), N̄ = τ_{k−1} − M̄ q̈_{k−1} with q̈ from the measured velocity", "scheme = \"tdc\"", "initial_m = [3.0, 0.2]"),
    v!("adrc", true, "baseline: active disturbance rejection control (Han; Gao 2003), M̄ = diag(6, 0.35), N̄ = −M̄ f̂ from a linear ESO on q of bandwidth 100 rad/s", "scheme = \"adrc\"", "initial_m = [6.0, 0.35]", "adrc_bandwidth = 100.0"),
    v!("adrc-diff", true, "adrc with ė from the 30 Hz differentiator (no velocity sensor)", "scheme = \"adrc\"", "initial_m = [6.0, 0.35]", "adrc_bandwidth = 100.0", diff!()),
    v!("tdc-diff", true, "tdc with the velocity of the 30 Hz differentiator (no velocity sensor)", "scheme = \"tdc\"", "initial_m = [3.0, 0.2]", diff!()),
    v!("mf-T0.1", false, "the paper's scheme with the paper's own T = 0.1 s under noise too", "window_s = 0.1"),
    v!("mf-diff", true, "mf, but ė from a causal 30 Hz differentiator of the noisy q (the velocity a controller without a velocity sensor has)", diff!()),
    v!("mf-T0.3", false, "tried: mf with a longer window T = 0.3 s under noise", "window_s = 0.3"),
    v!("mf-smooth", false, "tried: mf with higher-order functions (sin^8..16, poly 6–10), stronger low-pass", smooth_bank!()),
    v!("mf-slow", false, "tried: mf with a 4× tighter M̄ step bound (0.005 per cycle)", "step_bound = { m = 0.005 }"),
    v!("mf-smooth-T0.3", false, "tried: both of the above: higher-order functions and T = 0.3 s", "window_s = 0.3", smooth_bank!()),
    v!("mf-cond", false, "tried: mf that keeps its previous estimate whenever cond > 1e3 (poorly excited windows)", "max_cond = 1e3"),
    v!("mf-diff-cond", false, "tried: mf-diff and mf-cond together", diff!(), "max_cond = 1e3"),
    v!("fd", true, "same estimator, finite-difference accelerations instead of modulating functions", "scheme = \"fd\""),
    v!("computed-torque", true, "true model (upper bound)", "scheme = \"computed-torque\""),
    v!("pid", true, "M̄ = I, N̄ = 0 (model-free bound)", "scheme = \"pid\""),
];

/// One run's figures.
#[derive(Debug, Clone)]
pub struct RunResult {
    pub scenario: String,
    pub noise: &'static str,
    pub variant: &'static str,
    pub seed: u64,
    pub summary: TrackingSummary,
    pub cond_median: f64,
    pub cond_max: f64,
    pub us_per_cycle: f64,
}

/// Builds the scenario variant: base file, noise on q and τ, controller scheme and window.
pub fn variant_scenario(
    base: &Scenario,
    noise: &str,
    v: &Variant,
    seed: u64,
    duration_s: Option<f64>,
) -> Scenario {
    let mut s = base.clone();
    s.seed = seed;
    if let Some(d) = duration_s {
        s.duration_s = d;
        s.timeline.retain(|e| e.t < d);
    }
    use plant::config::NoiseKindConfig as K;
    let kind = match noise {
        "hp30" | "hp30+v" => K::Hp30,
        "w30" => K::W30,
        _ => K::None,
    };
    let n = NoiseConfig {
        kind,
        ..NoiseConfig::default()
    };
    s.plant.noise.q = n.clone();
    if noise == "hp30+v" {
        s.plant.noise.qd = n.clone();
    }
    s.plant.noise.tau = n;
    // The variants are compile-time tables checked by a unit test: cannot fail.
    if let Ok(c) = v.config(&base.controller, noise) {
        s.controller = c;
    }
    s
}

/// Runs one case.
pub fn run_case(
    path: &Path,
    base: &Scenario,
    noise: &'static str,
    v: &Variant,
    seed: u64,
    duration_s: Option<f64>,
) -> Result<RunResult, ConfigError> {
    run_case_path(
        path,
        base,
        noise,
        v,
        seed,
        duration_s,
        NoisePath::Everywhere,
    )
}

/// [`run_case`] with the noise reaching the controller by `path` (the error split).
pub fn run_case_path(
    path: &Path,
    base: &Scenario,
    noise: &'static str,
    v: &Variant,
    seed: u64,
    duration_s: Option<f64>,
    noise_path: NoisePath,
) -> Result<RunResult, ConfigError> {
    let file = variant_scenario(base, noise, v, seed, duration_s);
    let p = prepare_parsed(path, file)?;
    let t0 = std::time::Instant::now();
    let run = lockstep::run_noise(&p, noise_path);
    let us = t0.elapsed().as_secs_f64() * 1e6 / run.cycles.max(1) as f64;
    let ks: Vec<u64> = run.changes.iter().map(|c| c.0).collect();
    let summary = tracking(&run.rows, p.file.judge_after_s, &ks, 0.004);
    let (cond_median, cond_max) = cond_stats(&run.rows);
    let name = p.name.trim_end_matches("-noisefree").to_string();
    Ok(RunResult {
        scenario: name,
        noise,
        variant: v.name,
        seed,
        summary,
        cond_median,
        cond_max,
        us_per_cycle: us,
    })
}

fn cond_stats(rows: &[SignalRow]) -> (f64, f64) {
    let mut c: Vec<f64> = rows
        .iter()
        .map(|r| r.cond)
        .filter(|c| *c > 0.0 && c.is_finite())
        .collect();
    if c.is_empty() {
        return (0.0, 0.0);
    }
    c.sort_by(|a, b| a.total_cmp(b));
    (c[c.len() / 2], c[c.len() - 1])
}

/// The paper's claim for a scenario, for the table.
pub fn paper_claim(scenario: &str, noise: &str) -> &'static str {
    match (
        scenario.contains("payload"),
        scenario.contains("initial"),
        noise,
    ) {
        (true, _, "hp30") => "< 0.003 rad, ≈0.3 s to re-estimate (30 dB noise)",
        (false, false, "hp30") => "< 0.004 rad (30 dB noise)",
        (_, true, "hp30") => "\"robust, fast convergence\" (Fig. 5)",
        _ => "— (the paper shows noisy runs only)",
    }
}

/// Runs of one (scenario prefix, noise, variant) cell.
pub(crate) fn cell<'a>(
    results: &'a [RunResult],
    sc: &'a str,
    noise: &'a str,
    var: &'a str,
) -> impl Iterator<Item = &'a RunResult> {
    results
        .iter()
        .filter(move |r| r.scenario.starts_with(sc) && r.noise == noise && r.variant == var)
}

/// Mean of the worst joint's max |e| over a cell's runs (None: no runs).
pub(crate) fn cell_mean(results: &[RunResult], sc: &str, noise: &str, var: &str) -> Option<f64> {
    let v: Vec<f64> = cell(results, sc, noise, var)
        .map(|r| r.summary.overall.worst_max())
        .collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// (diverged, runs) of a cell.
pub(crate) fn cell_diverged(
    results: &[RunResult],
    sc: &str,
    noise: &str,
    var: &str,
) -> (usize, usize) {
    let v: Vec<bool> = cell(results, sc, noise, var)
        .map(|r| r.summary.diverged)
        .collect();
    (v.iter().filter(|d| **d).count(), v.len())
}

/// Runs `f` over `jobs` on both cores, keeping the jobs' order.
pub(crate) fn par_map<J: Sync, R: Send>(jobs: &[J], f: impl Fn(&J) -> R + Sync) -> Vec<R> {
    let mut out: Vec<(usize, R)> = std::thread::scope(|sc| {
        let hs: Vec<_> = (0..2)
            .map(|t| {
                let f = &f;
                sc.spawn(move || {
                    jobs.iter()
                        .enumerate()
                        .skip(t)
                        .step_by(2)
                        .map(|(i, j)| (i, f(j)))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        hs.into_iter()
            .flat_map(|h| h.join().unwrap_or_default())
            .collect()
    });
    out.sort_by_key(|p| p.0);
    out.into_iter().map(|p| p.1).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metrics::ErrorStats;

    fn run(sc: &str, noise: &'static str, variant: &'static str, max: f64) -> RunResult {
        RunResult {
            scenario: sc.into(),
            noise,
            variant,
            seed: 1,
            summary: TrackingSummary {
                judge_after_s: 0.5,
                settle_tol_rad: 0.004,
                overall: ErrorStats {
                    max: vec![max, max / 2.0],
                    rms: vec![max / 4.0, max / 8.0],
                    samples: 100,
                },
                phases: vec![],
                changes: vec![],
                m_rel_err_rms: 0.1,
                m_rel_err_max: 0.2,
                n_err_rms: vec![0.0, 0.0],
                diverged: !(max < 1.0),
                m_rank_cycles: vec![],
            },
            cond_median: 1.0,
            cond_max: 1.0,
            us_per_cycle: 1.0,
        }
    }

    #[test]
    fn findings_state_what_the_runs_gave_not_a_fixed_text() {
        let rs = vec![
            run("paper-nominal", "none", "mf", 0.002),
            run("paper-nominal", "hp30", "mf", 0.01),
            run("paper-nominal", "hp30", "mf-T0.1", 0.05),
            run("paper-nominal", "hp30", "pid", 0.03),
            run("paper-nominal", "hp30", "computed-torque", 0.001),
            run("paper-nominal", "hp30", "fd", f64::INFINITY),
            run("paper-nominal", "w30", "mf", 5.0),
            run("paper-nominal", "w30", "mf-T0.1", 0.02),
        ];
        let t = findings(&rs);
        assert!(t.contains("paper-nominal 0.0020 rad"), "{t}");
        assert!(
            t.contains("by paper-nominal 5.000× (0.0500 against 0.0100 rad)"),
            "{t}"
        );
        // w30: one of the two estimating variants diverged, and the text says exactly that.
        assert!(t.contains("`mf` 1 of 1, `mf-T0.1` 0 of 1"), "{t}");
        assert!(
            t.contains("Under hp30, estimating controllers diverged in: `fd` 1 of 1"),
            "{t}"
        );
        // mf-T0.1 (0.05) and fd (∞) are worse than PID (0.03) on hp30.
        assert!(t.contains("paper-nominal hp30: `mf-T0.1`, `fd`"), "{t}");
        assert!(
            t.contains("Better than computed torque with the true model — none"),
            "{t}"
        );
        // A different outcome gives a different text.
        let mut rs2 = rs.clone();
        rs2[6] = run("paper-nominal", "w30", "mf", 0.01);
        assert!(findings(&rs2).contains("`mf` 0 of 1"));
    }

    #[test]
    fn the_fig2_text_uses_the_measured_responses() {
        let rows = vec![
            ("SMF".to_string(), 21.0, 10.0, 30.0, 130.0),
            ("PMF".to_string(), 22.0, 10.0, 30.0, 140.0),
            ("FMF".to_string(), 60.0, 10.0, 90.0, 40.0),
            ("HMF".to_string(), 111.0, 50.0, 150.0, 35.0),
        ];
        let t = fig2_text(&rows);
        assert!(
            t.contains("peak at 21.0 and 22.0 Hz") && t.contains("130 and 140 dB"),
            "{t}"
        );
        assert!(
            t.contains("only 40 and 35 dB") && t.contains("HMF peaks at 111.0 Hz"),
            "{t}"
        );
        assert!(t.contains("the paper's reason to drop them"));
        let mut same = rows.clone();
        same[2].4 = 150.0;
        same[3].4 = 150.0;
        assert!(!fig2_text(&same).contains("reason to drop"));
    }
}
