//! The monitor's commands that need no running loop: `sim` (lockstep), `replay`, `results`,
//! and what the live commands share with them (report files, the setup block, run folders).

use anyhow::{anyhow, bail, Context, Result};
use monitor::recording::Recorder;
use monitor::report::{self, Summary};
use monitor::schema::Wire;
use monitor::signals::{self, SignalRow};
use monitor::signals::{CsvThread, SIM_CSV_BATCH};
use monitor::sink::RowSink;
use monitor::timing::Timing;
use monitor::{plots, scenario, study::lockstep};
use protocol::PERIOD_S;
use std::path::{Path, PathBuf};

/// A run folder's time stamp, UTC `yyyymmdd-hhmmss`.
pub fn stamp() -> String {
    let t = humantime::format_rfc3339_seconds(std::time::SystemTime::now()).to_string();
    // 2026-12-15T08:16:00Z → 20261215-081600
    let digits: String = t.chars().filter(char::is_ascii_digit).collect();
    format!("{}-{}", &digits[..8], &digits[8..14])
}

/// `monitor sim`: a scenario in lockstep, its report and plots.
pub fn sim(path: &Path, out: Option<PathBuf>, no_plots: bool, record: bool) -> Result<()> {
    let p = scenario::prepare(path)?;
    let out = out.unwrap_or_else(|| PathBuf::from("runs").join(format!("{}-sim", p.name)));
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let mut rec = if record {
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
        Some(r)
    } else {
        None
    };
    let mut rec_err: Option<String> = None;
    // signals.csv is written on the other core while the run goes on, in batches of rows; the
    // rows also go where a live run's go (the event log, the tracking accumulator, the plots'
    // envelope), so memory stays constant however long the scenario.
    let csv_path = out.join("signals.csv");
    let mut csv = CsvThread::start(&csv_path, SIM_CSV_BATCH)
        .with_context(|| format!("creating {}", csv_path.display()))?;
    let mut events = monitor::events::EventLog::default();
    let mut sink = RowSink::new(p.file.judge_after_s);
    let mut first: Option<SignalRow> = None;
    // the streams as a live monitor counts them: every message of every cycle arrives
    let mut seq = Timing::default().seq;
    let t0 = std::time::Instant::now();
    let run = lockstep::run_streamed(&p, lockstep::NoisePath::Everywhere, &mut |c, row| {
        events.see(c, row.t);
        sink.push(row, &events);
        for (i, k) in [
            c.sample.map(|x| x.k),
            c.command.map(|x| x.k),
            c.telemetry.map(|x| x.k),
            Some(c.truth.k),
        ]
        .into_iter()
        .enumerate()
        {
            if let Some(k) = k {
                seq[i].see(k);
            }
        }
        if first.is_none() {
            first = Some(*row);
        }
        csv.push(*row);
        let Some(r) = rec.as_mut() else { return };
        let mut put = |w: Wire| {
            if rec_err.is_none() {
                if let Err(e) = r.put(&w) {
                    rec_err = Some(e.to_string());
                }
            }
        };
        if let Some(s) = c.sample {
            put(Wire::Sample(s));
        }
        if let Some(x) = c.command {
            put(Wire::Command(x));
        }
        if let Some(t) = c.telemetry {
            put(Wire::Telemetry(t));
        }
        put(Wire::Truth(c.truth));
    });
    events.close();
    let wall = t0.elapsed().as_secs_f64();
    // each controller change as the controller process publishes it: the TOML it named
    let published: Vec<(u64, String)> = run
        .controller_changes
        .iter()
        .map(|(k, i)| {
            let c = p.timeline[*i].1.controller.clone().unwrap_or_default();
            (*k, toml::to_string(&c).unwrap_or_default())
        })
        .collect();
    if let Some(mut r) = rec.take() {
        for (k, text) in &published {
            r.put(&Wire::SettingsChange(monitor::schema::pb::SettingsChange {
                k: *k,
                t: *k as f64 * PERIOD_S,
                text: text.clone(),
            }))?;
        }
        for (epoch, (k, _)) in (0u64..).zip(&run.changes) {
            r.put(&Wire::ParamChange(monitor::schema::pb::ParamChange {
                k: *k,
                t: *k as f64 * PERIOD_S,
                from_epoch: epoch,
                to_epoch: epoch + 1,
            }))?;
        }
        if let Some(e) = rec_err {
            bail!("recording.mcap: {e}");
        }
        let n = r.finish()?;
        println!("recording.mcap: {n} messages");
    }
    csv.finish().context("writing signals.csv")?;
    let ks: Vec<u64> = run.changes.iter().map(|c| c.0).collect();
    let s = sink.acc.finish();
    println!(
        "scenario {} ({} cycles, lockstep {:.0}x real time)",
        p.name,
        run.cycles,
        run.cycles as f64 * PERIOD_S / wall
    );
    print!("{}", report::tracking_txt(&s));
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
    // each change in the words a live report uses (the plant's epochs, as the streams show
    // them); what each timeline entry set is listed after, as `monitor run` lists what it sent
    let changes: Vec<(u64, f64, String)> = events
        .changes
        .iter()
        .map(|c| (c.k, c.t, c.describe()))
        .collect();
    let applied: Vec<String> = run
        .changes
        .iter()
        .map(|(k, i)| monitor::timeline::describe_applied(&p.timeline[*i].1, *k))
        .collect();
    let timing = Timing {
        seq,
        ..Timing::default()
    };
    let mut summary = report::summarize(&p.name, setup_block(&[]), &timing, changes, Some(s));
    summary.controller_changes =
        monitor::timeline::controller_changes(&events.controller_changes, &published);
    summary.cycles = run.cycles;
    summary.duration_s = run.cycles as f64 * PERIOD_S;
    summary.metrics.clear();
    for (what, t) in [
        ("torque saturated", &events.saturated),
        ("out of range", &events.out_of_range),
    ] {
        if t.cycles > 0 {
            println!("  {what}: {}", t.describe());
        }
    }
    summary.events = Some(events);
    write_reports(&out, &summary)?;
    if !applied.is_empty() {
        let path = out.join("report.txt");
        let mut txt = std::fs::read_to_string(&path).context("report.txt")?;
        txt.push_str("\ntimeline as applied by the lockstep\n");
        for a in &applied {
            txt.push_str(&format!("  {a}\n"));
        }
        std::fs::write(&path, txt).context("report.txt")?;
    }
    if !no_plots {
        let marks: Vec<f64> = ks.iter().map(|k| *k as f64 * PERIOD_S).collect();
        plots::signal_plots(&out, &p.name, &sink.env.rows(), &marks)
            .map_err(|e| anyhow!("plots: {e}"))?;
    }
    // the rows are not kept: this stays flat however long the scenario (tests/tests/viewers.rs)
    if let Some(mb) = peak_memory_mb() {
        println!("sim: peak memory {mb:.1} MB (VmHWM)");
    }
    println!("wrote {}", out.display());
    Ok(())
}

/// `report.txt` and `summary.json` of a run.
pub fn write_reports(out: &Path, s: &Summary) -> Result<()> {
    std::fs::write(out.join("report.txt"), report::report_txt(s)).context("report.txt")?;
    std::fs::write(out.join("summary.json"), serde_json::to_string_pretty(s)?)
        .context("summary.json")?;
    Ok(())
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
