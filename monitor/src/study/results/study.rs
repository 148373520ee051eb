//! `write_study`: every run of the study, in parallel, then RESULTS.md and its figures.

use super::*;
use crate::study::results as res;
use std::path::PathBuf;

/// Window lengths of the error-against-T figure, s.
pub const SWEEP_T: [f64; 7] = [0.03, 0.05, 0.075, 0.1, 0.15, 0.2, 0.3];
/// Regressors of the error-against-T figure.
pub const SWEEP_REGRESSORS: [(&str, &str); 2] = [
    ("∫g″q (paper)", "regressor = \"position\""),
    ("−∫g′q̇", "regressor = \"velocity\""),
];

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

/// The paper's three scenarios, each with its noise-free file's path and contents.
type Bases = Vec<(PathBuf, Scenario)>;

/// The study's scenarios, by the name of their noise-free file.
const NAMES: [&str; 3] = ["paper-nominal", "paper-payload", "paper-initial-condition"];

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
    if seeds == 0 || seeds > 100 {
        return Err(StudyError::Seeds);
    }
    let t_start = std::time::Instant::now();
    let mut bases = Vec::new();
    for n in NAMES {
        let path = dir.join(format!("{n}-noisefree.toml"));
        let file = Scenario::load(&path)?;
        bases.push((path, file));
    }
    let results = run_variants(&bases, seeds, duration)?;
    let split = run_split(&bases, seeds, duration, &results)?;
    let sweep_seeds = seeds.min(3);
    let sweep_curves = run_window_sweep(&bases, sweep_seeds, duration)?;
    let wall = t_start.elapsed().as_secs_f64();
    let figures = write_figures(&bases, figs, sweep_seeds, &sweep_curves, duration)?;
    let mut md = render(Render {
        seeds,
        sweep_seeds,
        out,
        figs,
        duration,
        wall,
        results: &results,
        split: &split,
        sweep_curves: &sweep_curves,
        figures: &figures,
    });
    md.push_str(&arms_section(dir)?);
    md.push_str(&scale_section(dir)?);
    md.push_str(&switch_section(dir)?);
    md.push_str(&mujoco_section(dir)?);
    std::fs::write(out, md).map_err(io(out))?;
    Ok((results.len(), wall))
}

/// An I/O error on `what`, as the study reports it.
fn io(what: &Path) -> impl Fn(std::io::Error) -> StudyError {
    let w = what.display().to_string();
    move |e: std::io::Error| StudyError::Io(w.clone(), e)
}

/// Every scenario × noise × variant × seed (the window and bank variants, which are about
/// noise, only with noise), on two threads, in the study's order.
fn run_variants(
    bases: &Bases,
    seeds: u64,
    duration: Option<f64>,
) -> Result<Vec<res::RunResult>, StudyError> {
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
    let mut results = par_map(&jobs, |&(bi, noise, vi, seed)| {
        res::run_case(
            &bases[bi].0,
            &bases[bi].1,
            noise,
            &VARIANTS[vi],
            seed,
            duration,
        )
    })
    .into_iter()
    .collect::<Result<Vec<_>, ConfigError>>()?;
    let order = |r: &res::RunResult| {
        (
            NAMES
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
    Ok(results)
}

/// The error split: the same seeds with the noise reaching the estimator only, and the bias
/// (without noise, with the window the noisy case uses; the study's noise-free rows use the
/// preset's 0.1 s; deterministic, so one run).
fn run_split(
    bases: &Bases,
    seeds: u64,
    duration: Option<f64>,
    results: &[res::RunResult],
) -> Result<Vec<SplitRow>, StudyError> {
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
    Ok(split_rows(results, &est_only, &bias))
}

/// One curve of the error-against-T figure: its label and (T, mean max |e| in mrad) points.
type Curve = (String, Vec<(f64, f64)>);

/// Error against the window length, paper-nominal, both regressors, noise-free (one run) and
/// hp30 (`sweep_seeds` seeds): a curve per regressor and noise.
fn run_window_sweep(
    bases: &Bases,
    sweep_seeds: u64,
    duration: Option<f64>,
) -> Result<Vec<Curve>, StudyError> {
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
    for (ri, (rname, _)) in SWEEP_REGRESSORS.iter().enumerate() {
        for noise in ["none", "hp30"] {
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
    Ok(sweep_curves)
}

/// The window sweep as a markdown table: a row per T, a column per curve, rad.
fn sweep_table(sweep_curves: &[Curve]) -> String {
    let mut sweep_md = String::from("| T (s) |");
    for c in sweep_curves {
        sweep_md.push_str(&format!(" {} |", c.0));
    }
    sweep_md.push_str("\n|---|");
    for _ in sweep_curves {
        sweep_md.push_str("---|");
    }
    sweep_md.push('\n');
    for (ti, t) in SWEEP_T.iter().enumerate() {
        sweep_md.push_str(&format!("| {t} |"));
        for c in sweep_curves {
            sweep_md.push_str(&format!(" {} |", f(c.1[ti].1 * 1e-3)));
        }
        sweep_md.push('\n');
    }
    sweep_md
}

/// What the figures give the document: Fig. 2's table and each scenario's Fig. 3–5 folder.
struct Figures {
    fig2: Vec<(String, f64, f64, f64, f64)>,
    links: Vec<(String, PathBuf)>,
}

/// Fig. 2 (the weights' Bode plot), the error-against-T plot, and each scenario's Fig. 3–5
/// signal plots (hp30, mf, seed 1) under `figs`.
fn write_figures(
    bases: &Bases,
    figs: &Path,
    sweep_seeds: u64,
    sweep_curves: &[Curve],
    duration: Option<f64>,
) -> Result<Figures, StudyError> {
    use crate::plots;
    std::fs::create_dir_all(figs).map_err(io(figs))?;
    let fig2 = res::fig2_table(protocol::PERIOD_S, 100, 10.0);
    fig2_plot(&figs.join("fig2-bode.png"))?;
    plots::line_plot(
        &figs.join("error-vs-window.png"),
        &format!("paper-nominal: mean max |e| against the window T (hp30: {sweep_seeds} seeds)"),
        "window T (s)",
        "max |e| (mrad, log)",
        sweep_curves,
        true,
    )
    .map_err(|e| StudyError::Plot(e.to_string()))?;
    let mut links = Vec::new();
    for (bi, n) in NAMES.iter().enumerate() {
        let file = res::variant_scenario(&bases[bi].1, "hp30", &VARIANTS[0], 1, duration);
        let p = prepare_parsed(&bases[bi].0, file)?;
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
        links.push((n.to_string(), d));
    }
    Ok(Figures { fig2, links })
}

/// Fig. 2 redone: the magnitude of four second-derivative weight families, 0–500 Hz.
fn fig2_plot(path: &Path) -> Result<(), StudyError> {
    use controller::mf::Weights;
    let labels = ["SMF sin^10", "PMF t^10(T-t)^10", "FMF K=2", "HMF K=2"];
    let fams: Vec<(&str, controller::mf::Family)> = labels
        .iter()
        .copied()
        .zip(controller::mf::fig2_families(10.0).map(|f| f.1))
        .collect();
    let curves: Vec<Curve> = fams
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
    crate::plots::bode_plot(
        path,
        "Fig. 2 redone: second-derivative weights, ℓ = 10, T = 0.1 s, Ts = 1 ms (line: 150 Hz)",
        &curves,
    )
    .map_err(|e| StudyError::Plot(e.to_string()))
}

/// What the paper's part of RESULTS.md is rendered from.
struct Render<'a> {
    seeds: u64,
    sweep_seeds: u64,
    out: &'a Path,
    figs: &'a Path,
    duration: Option<f64>,
    wall: f64,
    results: &'a [res::RunResult],
    split: &'a [SplitRow],
    sweep_curves: &'a [Curve],
    figures: &'a Figures,
}

/// The paper's part of RESULTS.md: the heading, the findings, the error split and window
/// sweep, the tracking table, Fig. 2 and the links to Fig. 3–5 (paths relative to `out`).
fn render(r: Render<'_>) -> String {
    let Render {
        seeds,
        sweep_seeds,
        out,
        figs,
        duration,
        wall,
        results,
        split,
        sweep_curves,
        figures,
    } = r;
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
    md.push_str(&res::findings(results));
    md.push_str("\n## Where the paper's error comes from\n\n");
    md.push_str(&format!("Each noisy case is run three ways with the same seeds: without noise (what is left is the window's own bias: the model τ = M̄q̈ + N̄0 + N̄1·s over T), \
with the noise reaching only the estimator (the law's e is computed from the true q, so no noise is fed back into τ), and with the noise everywhere. \
Mean over {seeds} seeds of the worst joint's max |e| (RMS in parentheses), rad; in brackets what each stage adds. Only the last column is a controller one could run.\n\n"));
    md.push_str(&split_table(split));
    md.push_str(&format!(
        "\n![error against window]({})\n\n",
        rel(&figs.join("error-vs-window.png"))
    ));
    md.push_str(&format!("Mean max |e| (rad) on paper-nominal against T, the paper's regressor (∫g″q) and the velocity regressor (−∫g′q̇), noise-free (1 run) and hp30 ({sweep_seeds} seeds):\n\n"));
    md.push_str(&sweep_table(sweep_curves));
    md.push_str(&split_text(split));
    md.push_str("\n## Tracking and estimation\n\n");
    md.push_str(&res::table(results));
    md.push_str("\nM̄ rel. err is the RMS over the judged samples of ‖M̄ − M(q)‖_F / ‖M(q)‖_F. M̄11 rise times are from the step of the true M11 at each payload change (ZZ1R 3.9 → 8 at 2 s, 8 → 5 at 5 s) to 50 % / 90 % of that jump. \
The condition number is max|r_ii| / min|r_ii| of the column-scaled QR (a lower bound of the 2-norm one). System size: 2 joints × 15 functions = 30 equations, 7 unknowns (fd: 32 equations at 16 points of the window).\n");
    md.push_str("\n## Fig. 2 redone: the modulating functions as FIR filters\n\n");
    md.push_str(&format!(
        "![Fig. 2]({})\n\n",
        rel(&figs.join("fig2-bode.png"))
    ));
    md.push_str("| family (ℓ = 10, T = 0.1 s, Ts = 1 ms) | peak at (Hz) | −3 dB band (Hz) | attenuation above 150 Hz, from the peak (dB) |\n|---|---|---|---|\n");
    for (n, fp, lo, hi, att) in &figures.fig2 {
        md.push_str(&format!(
            "| {n} | {fp:.2} | {lo:.2} – {hi:.2} | {att:.1} |\n"
        ));
    }
    md.push('\n');
    md.push_str(&res::fig2_text(&figures.fig2));
    md.push_str("\n## Fig. 3–5 redone (lockstep, hp30, mf, seed 1)\n\n");
    for (n, d) in &figures.links {
        md.push_str(&format!(
            "- {n}: [M̄ vs M]({}) · [N̄ vs N]({}) · [torque]({}) · [tracking error]({})\n",
            rel(&d.join("m_estimate.png")),
            rel(&d.join("n_estimate.png")),
            rel(&d.join("torque.png")),
            rel(&d.join("tracking_error.png"))
        ));
    }
    md
}
