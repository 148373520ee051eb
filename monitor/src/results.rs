//! `monitor results`: the paper's three scenarios × noise × controllers × seeds in lockstep, and
//! the table of RESULTS.md with the paper's claims beside each row.

use crate::lockstep::{self, NoisePath};
use crate::metrics::{tracking, TrackingSummary};
use crate::scenario::{prepare_parsed, Scenario};
use crate::signals::SignalRow;
use controller::{ControllerConfig, Scheme};
use plant::config::NoiseConfig;
use scenario::ConfigError;
use std::fmt::Write as _;
use std::path::Path;

/// Noise settings of the study.
/// `hp30+v`: hp30 on the measured velocity as well (the presets' q̇ is noise-free).
pub const NOISES: [&str; 4] = ["none", "hp30", "hp30+v", "w30"];

/// One controller variant of the study: a name, what it is, and its `[controller]` settings
/// (TOML, written over the scenario's law settings: scheme and its own settings, and any law
/// setting it changes). An mf or fd variant that gives no `window_s` takes the preset's: 0.1 s
/// without noise, 0.2 s with.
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
        let scheme = t.get("scheme").and_then(|v| v.as_str()).unwrap_or("mf");
        if let Some(w) = self.window_s {
            t.insert("window_s".into(), toml::Value::Float(w));
        } else if (scheme == "mf" || scheme == "fd") && !t.contains_key("window_s") {
            let w = if noise == "none" { 0.1 } else { 0.2 };
            t.insert("window_s".into(), toml::Value::Float(w));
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
pub const VARIANTS: [Variant; 21] = [
    v!("mf", true, "the paper's scheme, default bank, T = 0.1 s (no noise) / 0.2 s (noise)", ""),
    v!("mf-v", true, "beyond the paper: the M̄ columns from the measured velocity (−∫g′q̇ instead of ∫g″q), T = 0.05 s; needs a velocity sensor (the presets' q̇ is noise-free)", "window_s = 0.05", "regressor = \"velocity\""),
    v!("mf-v-tdc", true, "mf-v's M̄, with N̄ by time-delay estimation (N̄ = τ_{k−1} − M̄ q̈_{k−1}, q̈ from the measured velocity) instead of the window's N̄0 + N̄1·T", "window_s = 0.05", "regressor = \"velocity\"", "n_source = { source = \"tdc\" }"),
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

/// Mean and worst of a figure over seeds (worst = max; NaN/∞ count as worst).
fn mean_worst(v: impl Iterator<Item = f64>) -> (f64, f64) {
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

fn f(x: f64) -> String {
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

fn opt_s(v: &[Option<f64>]) -> String {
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

/// Runs of one (scenario prefix, noise, variant) cell.
fn cell<'a>(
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
fn cell_mean(results: &[RunResult], sc: &str, noise: &str, var: &str) -> Option<f64> {
    let v: Vec<f64> = cell(results, sc, noise, var)
        .map(|r| r.summary.overall.worst_max())
        .collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// (diverged, runs) of a cell.
fn cell_diverged(results: &[RunResult], sc: &str, noise: &str, var: &str) -> (usize, usize) {
    let v: Vec<bool> = cell(results, sc, noise, var)
        .map(|r| r.summary.diverged)
        .collect();
    (v.iter().filter(|d| **d).count(), v.len())
}

/// Window lengths of the error-against-T figure, s.
pub const SWEEP_T: [f64; 7] = [0.03, 0.05, 0.075, 0.1, 0.15, 0.2, 0.3];
/// Regressors of the error-against-T figure.
pub const SWEEP_REGRESSORS: [(&str, &str); 2] = [
    ("∫g″q (paper)", "regressor = \"position\""),
    ("−∫g′q̇", "regressor = \"velocity\""),
];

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

/// Runs `f` over `jobs` on both cores, keeping the jobs' order.
fn par_map<J: Sync, R: Send>(jobs: &[J], f: impl Fn(&J) -> R + Sync) -> Vec<R> {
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

fn mean_max_rms<'a>(rs: impl Iterator<Item = &'a RunResult>) -> (f64, f64) {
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
fn cell_max_rms(results: &[RunResult], sc: &str, noise: &str, var: &str) -> Option<(f64, f64)> {
    let v: Vec<&RunResult> = cell(results, sc, noise, var).collect();
    (!v.is_empty()).then(|| mean_max_rms(v.into_iter()))
}

/// The model-free estimators against time-delay control and ADRC, with a velocity sensor and
/// without one (the 30 Hz differentiator), per scenario and noise: who has the lowest mean max
/// |e| and the lowest mean RMS. Derived from the runs.
fn findings_baselines(results: &[RunResult]) -> String {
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

fn findings_hp30(results: &[RunResult]) -> String {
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

/// Why the study could not be written.
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    #[error("--seeds must be 1..=100")]
    Seeds,
    #[error(transparent)]
    Config(#[from] scenario::ConfigError),
    #[error("plot: {0}")]
    Plot(String),
    #[error("{0}: {1}")]
    Io(String, std::io::Error),
}

/// `monitor results`: runs the study (the paper's three scenarios × noise × variants × seeds,
/// on two threads) and writes RESULTS.md at `out` with its figures under `figs`. Returns the
/// number of runs and the wall time, s.
pub fn write_study(
    seeds: u64,
    out: &Path,
    figs: &Path,
    dir: &Path,
    duration: Option<f64>,
) -> Result<(usize, f64), StudyError> {
    use crate::results as res;
    use crate::{plots, scenario};
    let io = |what: &Path| {
        let w = what.display().to_string();
        move |e: std::io::Error| StudyError::Io(w.clone(), e)
    };
    if seeds == 0 || seeds > 100 {
        return Err(StudyError::Seeds);
    }
    let t_start = std::time::Instant::now();
    let names = ["paper-nominal", "paper-payload", "paper-initial-condition"];
    let mut bases = Vec::new();
    for n in names {
        let path = dir.join(format!("{n}-noisefree.toml"));
        let file = scenario::Scenario::load(&path)?;
        bases.push((path, file));
    }
    let mut jobs = Vec::new();
    for (bi, _) in bases.iter().enumerate() {
        for noise in NOISES {
            for (vi, v) in VARIANTS.iter().enumerate() {
                // The window and bank variants are about noise; without noise they repeat mf.
                if noise == "none" && !v.noise_free_too {
                    continue;
                }
                for seed in 1..=seeds {
                    jobs.push((bi, noise, vi, seed));
                }
            }
        }
    }
    let results: Vec<res::RunResult> = std::thread::scope(|sc| {
        let chunks: Vec<Vec<_>> = (0..2)
            .map(|t| jobs.iter().skip(t).step_by(2).cloned().collect())
            .collect();
        let handles: Vec<_> = chunks
            .into_iter()
            .map(|chunk| {
                let bases = &bases;
                sc.spawn(move || {
                    chunk
                        .into_iter()
                        .map(|(bi, noise, vi, seed)| {
                            res::run_case(
                                &bases[bi].0,
                                &bases[bi].1,
                                noise,
                                &VARIANTS[vi],
                                seed,
                                duration,
                            )
                        })
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().unwrap_or_default())
            .collect::<Result<Vec<_>, ConfigError>>()
    })?;
    let mut results = results;
    let order = |r: &res::RunResult| {
        (
            names
                .iter()
                .position(|n| r.scenario.starts_with(n))
                .unwrap_or(9),
            NOISES.iter().position(|n| *n == r.noise).unwrap_or(9),
            VARIANTS
                .iter()
                .position(|v| v.name == r.variant)
                .unwrap_or(9),
            r.seed,
        )
    };
    results.sort_by_key(order);

    // The error split: the same seeds with the noise reaching the estimator only.
    let mut split_jobs = Vec::new();
    for (bi, _) in bases.iter().enumerate() {
        for noise in ["hp30", "w30"] {
            for name in SPLIT_VARIANTS {
                let vi = VARIANTS.iter().position(|v| v.name == name).unwrap_or(0);
                for seed in 1..=seeds {
                    split_jobs.push((bi, noise, vi, seed));
                }
            }
        }
    }
    let est_only = par_map(&split_jobs, |&(bi, noise, vi, seed)| {
        run_case_path(
            &bases[bi].0,
            &bases[bi].1,
            noise,
            &VARIANTS[vi],
            seed,
            duration,
            NoisePath::EstimatorOnly,
        )
    })
    .into_iter()
    .collect::<Result<Vec<_>, ConfigError>>()?;
    // The bias: without noise, but with the window the noisy case uses (the study's noise-free
    // rows use the preset's 0.1 s). Deterministic without noise: one run.
    let bias_jobs: Vec<(usize, usize)> = (0..bases.len())
        .flat_map(|bi| {
            SPLIT_VARIANTS
                .iter()
                .map(move |n| (bi, VARIANTS.iter().position(|v| v.name == *n).unwrap_or(0)))
        })
        .collect();
    let bias = par_map(&bias_jobs, |&(bi, vi)| {
        // the noisy case's window: the variant's own, else the preset's 0.2 s
        let noisy = VARIANTS[vi].config(&bases[bi].1.controller, "hp30");
        let v = Variant {
            window_s: noisy.ok().and_then(|c| c.window_s()),
            ..VARIANTS[vi]
        };
        run_case(&bases[bi].0, &bases[bi].1, "none", &v, 1, duration)
    })
    .into_iter()
    .collect::<Result<Vec<_>, ConfigError>>()?;
    let split = split_rows(&results, &est_only, &bias);

    // Error against the window length, paper-nominal, both regressors, with and without noise.
    let sweep_seeds = seeds.min(3);
    let mut sweep_jobs = Vec::new();
    for (ri, _) in SWEEP_REGRESSORS.iter().enumerate() {
        for noise in ["none", "hp30"] {
            for (ti, _) in SWEEP_T.iter().enumerate() {
                for seed in 1..=(if noise == "none" { 1 } else { sweep_seeds }) {
                    sweep_jobs.push((ri, noise, ti, seed));
                }
            }
        }
    }
    let sweep = par_map(&sweep_jobs, |&(ri, noise, ti, seed)| {
        let v = Variant {
            name: "sweep",
            what: "",
            controller: SWEEP_REGRESSORS[ri].1,
            noise_free_too: true,
            window_s: Some(SWEEP_T[ti]),
        };
        run_case(&bases[0].0, &bases[0].1, noise, &v, seed, duration)
            .map(|r| (ri, noise, ti, r.summary.overall.worst_max()))
    })
    .into_iter()
    .collect::<Result<Vec<_>, ConfigError>>()?;
    let mut sweep_curves = Vec::new();
    let mut sweep_md = String::from("| T (s) |");
    for (ri, (rname, _)) in SWEEP_REGRESSORS.iter().enumerate() {
        for noise in ["none", "hp30"] {
            sweep_md.push_str(&format!(" {rname}, {noise} |"));
            let pts: Vec<(f64, f64)> = SWEEP_T
                .iter()
                .enumerate()
                .map(|(ti, t)| {
                    let v: Vec<f64> = sweep
                        .iter()
                        .filter(|p| p.0 == ri && p.1 == noise && p.2 == ti)
                        .map(|p| p.3)
                        .collect();
                    (*t, v.iter().sum::<f64>() / v.len().max(1) as f64 * 1e3)
                })
                .collect();
            sweep_curves.push((format!("{rname}, {noise}"), pts));
        }
    }
    sweep_md.push_str("\n|---|");
    for _ in &sweep_curves {
        sweep_md.push_str("---|");
    }
    sweep_md.push('\n');
    for (ti, t) in SWEEP_T.iter().enumerate() {
        sweep_md.push_str(&format!("| {t} |"));
        for c in &sweep_curves {
            sweep_md.push_str(&format!(" {} |", f(c.1[ti].1 * 1e-3)));
        }
        sweep_md.push('\n');
    }
    let wall = t_start.elapsed().as_secs_f64();

    // Figures.
    std::fs::create_dir_all(figs).map_err(io(figs))?;
    let fig2 = res::fig2_table(protocol::PERIOD_S, 100, 10.0);
    {
        use controller::mf::Weights;
        let labels = ["SMF sin^10", "PMF t^10(T-t)^10", "FMF K=2", "HMF K=2"];
        let fams: Vec<(&str, controller::mf::Family)> = labels
            .iter()
            .copied()
            .zip(controller::mf::fig2_families(10.0).map(|f| f.1))
            .collect();
        let curves: Vec<(String, Vec<(f64, f64)>)> = fams
            .iter()
            .map(|(n, f)| {
                let w = Weights::new(*f, 100, protocol::PERIOD_S);
                (
                    n.to_string(),
                    (0..=1000)
                        .map(|i| {
                            (
                                i as f64 * 0.5,
                                20.0 * w
                                    .magnitude(i as f64 * 0.5, protocol::PERIOD_S)
                                    .max(1e-300)
                                    .log10(),
                            )
                        })
                        .collect(),
                )
            })
            .collect();
        plots::bode_plot(
            &figs.join("fig2-bode.png"),
            "Fig. 2 redone: second-derivative weights, ℓ = 10, T = 0.1 s, Ts = 1 ms (line: 150 Hz)",
            &curves,
        )
        .map_err(|e| StudyError::Plot(e.to_string()))?;
    }
    plots::line_plot(
        &figs.join("error-vs-window.png"),
        &format!("paper-nominal: mean max |e| against the window T (hp30: {sweep_seeds} seeds)"),
        "window T (s)",
        "max |e| (mrad, log)",
        &sweep_curves,
        true,
    )
    .map_err(|e| StudyError::Plot(e.to_string()))?;
    let mut fig_links = Vec::new();
    for (bi, n) in names.iter().enumerate() {
        let file = res::variant_scenario(&bases[bi].1, "hp30", &VARIANTS[0], 1, duration);
        let p = scenario::prepare_parsed(&bases[bi].0, file)?;
        let run = lockstep::run(&p);
        let d = figs.join(format!("{n}-hp30"));
        std::fs::create_dir_all(&d).map_err(io(&d))?;
        let marks: Vec<f64> = run.changes.iter().map(|c| c.0 as f64 * 1e-3).collect();
        plots::signal_plots(
            &d,
            &format!("{n} hp30 (mf, T = 0.2 s, seed 1)"),
            &run.rows,
            &marks,
        )
        .map_err(|e| StudyError::Plot(e.to_string()))?;
        fig_links.push((n.to_string(), d));
    }

    // The document.
    let rel = |p: &Path| -> String {
        let base = out
            .parent()
            .map(|b| {
                if b.as_os_str().is_empty() {
                    Path::new(".")
                } else {
                    b
                }
            })
            .unwrap_or(Path::new("."));
        pathdiff(p, base)
    };
    let mut md = String::new();
    md.push_str("# Results: the paper's claims against this implementation\n\n");
    md.push_str(&format!(
        "Produced by `monitor results --seeds {seeds}{}` from the repository as it stands ({} lockstep runs, {:.0} s on this machine). \
Lockstep = the plant and controller libraries in one process, exactly docs/design.md §1's cycle with no misses. Tracking error is the TRUE q − q_ref, \
judged after 0.5 s (initial condition: after 1 s). Velocity in the law: the plant's measured q̇, noise-free in every preset (docs/design.md §6), \
except in `hp30+v` (hp30 on q̇ too) and in the `-diff` controllers (ė from a differentiator of q). \
Noise is on q and τ. \"worst\" is the largest over seeds; a run is diverged when |e| exceeds 1 rad or goes non-finite. \
The baselines `tdc` and `adrc` were tuned on paper-payload hp30 (3 seeds) and run unchanged everywhere else.\n\n",
        duration.map(|d| format!(" --duration {d}")).unwrap_or_default(),
        results.len(),
        wall
    ));
    md.push_str("Controllers:\n\n");
    for v in VARIANTS {
        md.push_str(&format!("- `{}`: {}\n", v.name, v.what));
    }
    md.push_str("\n## Findings\n\n");
    md.push_str(&res::findings(&results));
    md.push_str("\n## Where the paper's error comes from\n\n");
    md.push_str(&format!("Each noisy case is run three ways with the same seeds: without noise (what is left is the window's own bias: the model τ = M̄q̈ + N̄0 + N̄1·s over T), \
with the noise reaching only the estimator (the law's e is computed from the true q, so no noise is fed back into τ), and with the noise everywhere. \
Mean over {seeds} seeds of the worst joint's max |e| (RMS in parentheses), rad; in brackets what each stage adds. Only the last column is a controller one could run.\n\n"));
    md.push_str(&split_table(&split));
    md.push_str(&format!(
        "\n![error against window]({})\n\n",
        rel(&figs.join("error-vs-window.png"))
    ));
    md.push_str(&format!("Mean max |e| (rad) on paper-nominal against T, the paper's regressor (∫g″q) and the velocity regressor (−∫g′q̇), noise-free (1 run) and hp30 ({sweep_seeds} seeds):\n\n"));
    md.push_str(&sweep_md);
    md.push_str(&split_text(&split));
    md.push_str("\n## Tracking and estimation\n\n");
    md.push_str(&res::table(&results));
    md.push_str("\nM̄ rel. err is the RMS over the judged samples of ‖M̄ − M(q)‖_F / ‖M(q)‖_F. M̄11 rise times are from the step of the true M11 at each payload change (ZZ1R 3.9 → 8 at 2 s, 8 → 5 at 5 s) to 50 % / 90 % of that jump. \
The condition number is max|r_ii| / min|r_ii| of the column-scaled QR (a lower bound of the 2-norm one). System size: 2 joints × 15 functions = 30 equations, 7 unknowns (fd: 32 equations at 16 points of the window).\n");
    md.push_str("\n## Fig. 2 redone: the modulating functions as FIR filters\n\n");
    md.push_str(&format!(
        "![Fig. 2]({})\n\n",
        rel(&figs.join("fig2-bode.png"))
    ));
    md.push_str("| family (ℓ = 10, T = 0.1 s, Ts = 1 ms) | peak at (Hz) | −3 dB band (Hz) | attenuation above 150 Hz, from the peak (dB) |\n|---|---|---|---|\n");
    for (n, fp, lo, hi, att) in &fig2 {
        md.push_str(&format!(
            "| {n} | {fp:.2} | {lo:.2} – {hi:.2} | {att:.1} |\n"
        ));
    }
    md.push('\n');
    md.push_str(&res::fig2_text(&fig2));
    md.push_str("\n## Fig. 3–5 redone (lockstep, hp30, mf, seed 1)\n\n");
    for (n, d) in &fig_links {
        md.push_str(&format!(
            "- {n}: [M̄ vs M]({}) · [N̄ vs N]({}) · [torque]({}) · [tracking error]({})\n",
            rel(&d.join("m_estimate.png")),
            rel(&d.join("n_estimate.png")),
            rel(&d.join("torque.png")),
            rel(&d.join("tracking_error.png"))
        ));
    }
    md.push_str(&arms_section(dir)?);
    std::fs::write(out, md).map_err(io(out))?;
    Ok((results.len(), wall))
}

/// The URDF arms shipped under `models/`, as their scenarios configure them; the
/// `published-*` ones are `monitor scenario`'s for the descriptions in `models/published/`
/// (armature 0.1, no controller settings but the scheme).
pub const ARM_SCENARIOS: [&str; 13] = [
    "arm3-noisefree",
    "arm3-hp30",
    "ur5-noisefree",
    "ur5-hp30",
    "panda-noisefree",
    "panda-hp30",
    "panda-payload-noisefree",
    "published-franka_panda",
    "published-ur5",
    "published-ur10",
    "published-kinova_j2s6s200",
    "published-unitree_z1",
    "published-xarm7",
];

/// The other arms: each arm scenario in lockstep (seed 1) with its own controller (mf), the
/// model-free PID bound (M̄ = the scenario's initial M̄, N̄ = 0) and computed torque with the
/// true model. Every figure is computed here.
pub fn arms_section(dir: &Path) -> Result<String, StudyError> {
    use crate::scenario;
    let mut md = String::from(
        "\n## Other arms: URDF models, n joints (lockstep, seed 1)\n\n\
The same binaries and the same model-free controller on the arms of `models/` (gravity 9.81 m/s² along −z). \
Each scenario sets `initial_m`, the order of each joint's inertia (a gain scale, see `controller/src/config.rs`), \
and the eigenvalue floor below the lightest joint. `pid` uses that M̄ with N̄ = 0 (with the paper's M̄ = I the wrist joints \
of these arms, 0.0001–0.03 kg·m², are unstable at 1 kHz). The `published-*` scenarios are what `monitor scenario --armature 0.1` \
writes for the descriptions in `models/published/`: no controller setting but the scheme (M̄ starts at I), a reference about \
each joint's mid-range posture; `adrc` and `tdc` run with their defaults there. The plant saturates each torque at the \
file's `<limit effort>`: `saturated` counts the cycles it clipped. max |e| and RMS are the worst joint's, after the \
scenario's `judge_after_s`.\n\n\
| scenario | joints | controller | max \\|e\\| (rad) | worst joint | RMS e (rad) | M̄ rel. err | saturated | diverged |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    for name in ARM_SCENARIOS {
        let path = dir.join(format!("{name}.toml"));
        let base = scenario::Scenario::load(&path)?;
        // A scenario shipped with the velocity regressor is also run with the paper's scheme.
        // Each case: a label and the settings written over the shipped ones.
        let mut cases: Vec<(String, &str)> = Vec::new();
        let shipped = base.controller.mf().map(|m| (m.regressor, m.window_s));
        if let Some((controller::estimator::Regressor::Velocity, w)) = shipped {
            cases.push((
                "mf (paper, T = 0.2 s)".into(),
                "regressor = \"position\"\nwindow_s = 0.2",
            ));
            cases.push((format!("mf-v (as shipped, T = {w} s)"), ""));
        } else {
            cases.push(("mf".into(), ""));
        }
        cases.push(("pid".into(), "scheme = \"pid\""));
        if name.starts_with("published-") {
            // The model-free baselines engineers use, with their defaults, on arms nobody
            // tuned anything for.
            cases.push(("adrc".into(), "scheme = \"adrc\""));
            cases.push(("tdc".into(), "scheme = \"tdc\""));
        }
        cases.push(("computed-torque".into(), "scheme = \"computed-torque\""));
        for (label, settings) in cases {
            let mut file = base.clone();
            let overlay: toml::Table = toml::from_str(settings)
                .map_err(|e| ConfigError::new(&path, format!("{label}: {e}")))?;
            file.controller = file
                .controller
                .overlaid(&overlay)
                .map_err(|e| ConfigError::new(&path, format!("{label}: {e}")))?;
            let scheme = file.controller.kind();
            let p = scenario::prepare_parsed(&path, file)?;
            let run = lockstep::run(&p);
            let ks: Vec<u64> = run.changes.iter().map(|c| c.0).collect();
            let t = tracking(&run.rows, p.file.judge_after_s, &ks, 0.004);
            let (j, max) =
                t.overall
                    .max
                    .iter()
                    .copied()
                    .enumerate()
                    .fold(
                        (0, 0.0f64),
                        |a, (j, v)| if v > a.1 || v.is_nan() { (j, v) } else { a },
                    );
            let rms = t.overall.rms.iter().copied().fold(0.0f64, f64::max);
            let m_err = if scheme == Scheme::ComputedTorque {
                "-".to_string()
            } else {
                format!("{:.3}", t.m_rel_err_rms)
            };
            let saturated = run
                .rows
                .iter()
                .filter(|r| r.flags & protocol::flags::SATURATED != 0)
                .count();
            md.push_str(&format!(
                "| {name} | {} | {label} | {max:.5} | {} | {rms:.6} | {m_err} | {saturated} | {} |\n",
                p.joints,
                j + 1,
                if t.diverged { "**yes**" } else { "no" }
            ));
        }
    }
    Ok(md)
}

/// `p` relative to `base`, for links in RESULTS.md.
fn pathdiff(p: &Path, base: &Path) -> String {
    scenario::relative_path(p, base)
        .to_string_lossy()
        .into_owned()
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
