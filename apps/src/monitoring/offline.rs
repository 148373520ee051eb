//! The monitor's commands that need no running loop: `sim` (lockstep), `replay`, `results`,
//! and what the live commands share with them (report files, the setup block, run folders).

use anyhow::{anyhow, bail, Context, Result};
use monitor::observer::{Finish, Observer};
use monitor::recording::tap::{Pace, Tap};
use monitor::recording::Recorder;
use monitor::report;
use monitor::signals::{self, SIM_CSV_BATCH};
use monitor::{scenario, study::lockstep};
use protocol::PERIOD_S;
use std::path::{Path, PathBuf};

/// A run folder's time stamp, UTC `yyyymmdd-hhmmss`.
pub fn stamp() -> String {
    let t = humantime::format_rfc3339_seconds(std::time::SystemTime::now()).to_string();
    // 2026-12-15T08:16:00Z → 20261215-081600
    let digits: String = t.chars().filter(char::is_ascii_digit).collect();
    format!("{}-{}", &digits[..8], &digits[8..14])
}

/// `monitor sim`: a scenario in lockstep, its report and plots. The cycles go to the observer
/// a live monitor feeds ([`Observer`]): the same report, signals.csv and recording.
pub fn sim(
    path: &Path,
    out: Option<PathBuf>,
    no_plots: bool,
    record: bool,
    starts: usize,
    as_run: Option<&Path>,
) -> Result<()> {
    let p = scenario::prepare(path)?;
    if starts > 0 && as_run.is_some() {
        bail!("--starts runs the scenario's own timeline, not a recording's (--as-run)");
    }
    let live = match as_run {
        Some(d) => {
            let file = if d.is_dir() {
                d.join("recording.mcap")
            } else {
                d.to_path_buf()
            };
            let r = monitor::study::replay::AsRun::read(&file)
                .map_err(|e| anyhow!("{}: {e}", file.display()))?;
            Some(r)
        }
        None => None,
    };
    let out = out.unwrap_or_else(|| PathBuf::from("runs").join(format!("{}-sim", p.name)));
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let tap = if record {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        // The lockstep's clock starts at 0: shown at the wall time of the simulation.
        let wall = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos() as i128)
            .unwrap_or(0);
        let file = out.join("recording.mcap");
        let r = Recorder::create(&file, wall, Some((&path.display().to_string(), &text)))
            .with_context(|| format!("creating {}", file.display()))?;
        Some(Tap::start(Some(r), None, wall, Pace::Wait).context("starting the recorder thread")?)
    } else {
        None
    };
    // signals.csv is written on the other core while the run goes on, in batches of rows
    let mut obs = Observer::new(&out, p.file.judge_after_s, SIM_CSV_BATCH, tap)?;
    let t0 = std::time::Instant::now();
    let run = match &live {
        Some(l) => lockstep::run_as(&p, l, &mut obs),
        None => lockstep::run_streamed(&p, lockstep::NoisePath::Everywhere, &mut obs),
    };
    let wall = t0.elapsed().as_secs_f64();
    let tracking = obs.rows.acc.finish();
    let first = obs.first;
    let applied: Vec<String> = run
        .changes
        .iter()
        .map(|(k, i)| monitor::timeline::describe_applied(&p.timeline[*i].1, *k))
        .collect();
    let done = obs.finish(Finish {
        scenario: &p.name,
        setup: setup_block(&[]),
        timed: None,
        failure: None,
        timeline: (!applied.is_empty())
            .then(|| ("timeline as applied by the lockstep".to_string(), applied)),
        plots: !no_plots,
        live_view: None,
    })?;
    if let Some(t) = done.tap {
        if let Some(e) = t.failed {
            bail!("recording.mcap: {e}");
        }
        println!("recording.mcap: {} messages", t.recorded.unwrap_or(0));
    }
    println!(
        "scenario {} ({} cycles, lockstep {:.0}x real time)",
        p.name,
        run.cycles,
        run.cycles as f64 * PERIOD_S / wall
    );
    print!("{}", report::tracking_txt(&tracking));
    if let (Some(found), Some(first)) = (&run.found_scale, first) {
        let n = first.joints;
        let f: Vec<String> = found.iter().map(|v| format!("{v:.4}")).collect();
        let m: Vec<String> = (0..n)
            .map(|j| format!("{:.4}", first.m[signals::tri(n, j, j)]))
            .collect();
        println!(
            "  joint scale found by the estimator's first second: {} kg·m² (diag M(q0): {})",
            f.join(" / "),
            m.join(" / ")
        );
    }
    if let Some(f) = run.m_factor {
        println!("  time-delay N̄: the law's M̄ is {f:.3} × the estimate");
    }
    if let Some(ev) = &done.summary.events {
        for (what, t) in [
            ("torque saturated", &ev.saturated),
            ("out of range", &ev.out_of_range),
        ] {
            if t.cycles > 0 {
                println!("  {what}: {}", t.describe());
            }
        }
    }
    #[cfg(feature = "mujoco")]
    if let Some(l) = dynamics::mujoco::warnings_line("sim") {
        println!("{l}");
    }
    if starts > 0 {
        println!("{}", starts_line(&p, tracking.overall.worst_max(), starts)?);
    }
    // the rows are not kept: this stays flat however long the scenario (tests/tests/viewers.rs)
    if let Some(mb) = peak_memory_mb() {
        println!("sim: peak memory {mb:.1} MB (VmHWM)");
    }
    println!("wrote {}", out.display());
    Ok(())
}

/// `monitor sim --starts N`: the run as written and N runs from starts 1 nrad away
/// ([`monitor::study::starts`]).
fn starts_line(p: &scenario::Prepared, as_written: f64, n: usize) -> Result<String> {
    use monitor::study::starts::{nudged_figures, Spread, NUDGE_RAD};
    let mut v = vec![as_written];
    v.extend(nudged_figures(p, n)?);
    let s = Spread::of(&v).expect("at least the run as written");
    Ok(format!(
        "  from {n} starts {NUDGE_RAD:e} rad away (q0 ± that on one joint each) and as written: worst joint's max |e| {} / {} / {} rad (min / median / max of {} runs), over 1.5 × as written in {}",
        report::error_figure(s.min, 5),
        report::error_figure(s.median, 5),
        report::error_figure(s.max, 5),
        s.runs,
        Spread::over(&v, 1.5 * as_written),
    ))
}

/// Machine facts plus the scheduling of each process of the loop as the kernel reports it.
pub fn setup_block(extra: &[(String, String)]) -> Vec<(String, String)> {
    let mut v = rt::machine_summary();
    v.extend(extra.iter().cloned());
    v
}

/// `monitor replay`: exit 0 identical, 1 different or incomplete (or an error).
pub fn replay_cmd(dir: &Path, scenario: Option<&Path>) -> Result<i32> {
    let file = if dir.is_dir() {
        dir.join("recording.mcap")
    } else {
        dir.to_path_buf()
    };
    let text = match scenario {
        Some(p) => Some((
            p,
            std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?,
        )),
        None => None,
    };
    let r = monitor::study::replay::replay(&file, text.as_ref().map(|(p, t)| (*p, t.as_str())))
        .map_err(|e| anyhow!("{}: {e}", file.display()))?;
    print!("{}", r.text());
    if let Some(mb) = peak_memory_mb() {
        println!("replay: peak memory {mb:.1} MB (VmHWM)");
    }
    Ok(if r.ok() { 0 } else { 1 })
}

/// This process's peak resident memory so far, MB (Linux `VmHWM`).
fn peak_memory_mb() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1e3)
}

/// `monitor results`: the lockstep study.
pub fn results(
    seeds: u64,
    out: &Path,
    figs: &Path,
    dir: &Path,
    duration: Option<f64>,
) -> Result<()> {
    let (runs, wall) = monitor::study::results::write_study(seeds, out, figs, dir, duration)?;
    println!("wrote {} ({runs} runs, {wall:.0} s)", out.display());
    Ok(())
}
