//! `monitor bench`: the loop against the machine's floor, measured side by side in one run.
//!
//! (a) the bare transport floor: a 64-byte ping-pong between two processes at 1 ms, over
//!     iceoryx2 (busy-poll and blocking events) and over a Unix datagram socket;
//! (b) the timer floor (cyclictest-like, SCHED_FIFO as the plant); (a) and (b) are in `floors`;
//! (c) the full three-process loop of a scenario, once per wait mode of plant and controller,
//!     with CPU time and peak memory of each process (wait4 / getrusage).

mod floors;

use super::attach::{attach, AttachArgs, Launcher};
use anyhow::{anyhow, bail, Context, Result};
pub use floors::peer;
use floors::{ping_pong, timer_floor};
use hdrhistogram::Histogram;
use monitor::timing::Timing;
use protocol::PERIOD_S;
use rt::{self, RtConfig};
use std::path::Path;
use std::time::Duration;
use transport::deployment;

fn hist() -> Histogram<u64> {
    monitor::timing::histogram()
}

/// One row of the table.
pub struct Row {
    pub name: String,
    pub h: Histogram<u64>,
}

fn us(h: &Histogram<u64>, q: f64) -> f64 {
    h.value_at_quantile(q) as f64 / 1e3
}

/// Resource use of a finished child.
#[derive(Debug, Clone, Copy, Default)]
pub struct Usage {
    pub cpu_s: f64,
    pub max_rss_kb: i64,
}

fn wait_usage(child: &mut std::process::Child) -> Usage {
    let mut status = 0;
    // SAFETY: rusage is plain data written by the kernel; the pid is our own child.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    let r = unsafe { libc::wait4(child.id() as i32, &mut status, 0, &mut ru) };
    if r <= 0 {
        return Usage::default();
    }
    let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    Usage {
        cpu_s: tv(ru.ru_utime) + tv(ru.ru_stime),
        max_rss_kb: ru.ru_maxrss,
    }
}

/// What one full-loop run gave.
pub struct LoopRun {
    pub mode: String,
    pub s2a: Histogram<u64>,
    pub wake: Histogram<u64>,
    pub floor: Histogram<u64>,
    pub cycle: Histogram<u64>,
    pub misses: u64,
    pub floor_overruns: u64,
    pub plant: Usage,
    pub controller: Usage,
    pub monitor_cpu_s: f64,
    pub monitor_rss_kb: i64,
    pub seconds: f64,
}

fn self_usage() -> (f64, i64) {
    // SAFETY: rusage is plain data written by the kernel.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut ru) };
    let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    (tv(ru.ru_utime) + tv(ru.ru_stime), ru.ru_maxrss)
}

/// (c): plant + controller with `mode`, attached by this process (in a thread) for `cycles`.
pub fn full_loop(
    scenario: &Path,
    mode: &str,
    cycles: u64,
    with_controller: bool,
    attach: &dyn Fn(&str, f64) -> Result<monitor::timing::Timing>,
) -> Result<LoopRun> {
    let bin = std::env::current_exe()?
        .parent()
        .map(Path::to_path_buf)
        .ok_or_else(|| anyhow!("no bin dir"))?;
    let dep = format!("benchloop{}", std::process::id());
    let secs = cycles as f64 * PERIOD_S;
    let cfg = scenario.to_string_lossy().to_string();
    // The plant runs half a second longer than the measurement: the attach measures `cycles`
    // cycles from the first it sees, so one that joins late on a loaded machine (a clean-clone
    // CI run: 191 of 300) still measures them all.
    let dur = format!("{}", secs + 0.5);
    let (cpu0, _) = self_usage();
    let mut plant = std::process::Command::new(bin.join("plant"))
        .args([
            "run",
            "--config",
            &cfg,
            "--deployment",
            &dep,
            "--wait-controller",
            // Alone: the plant waits 0.4 s for a controller that never comes, so the
            // attach (started 0.2 s in) sees it from its first tick.
            if with_controller { "10" } else { "0.4" },
            "--duration",
            &dur,
            "--wait",
            mode,
        ])
        .stderr(std::process::Stdio::null())
        .process_group(0)
        .spawn()
        .context("plant")?;
    std::thread::sleep(Duration::from_millis(200));
    let mut ctrl = with_controller
        .then(|| {
            std::process::Command::new(bin.join("controller"))
                .args([
                    "run",
                    "--config",
                    &cfg,
                    "--deployment",
                    &dep,
                    "--wait",
                    mode,
                ])
                .stderr(std::process::Stdio::null())
                .process_group(0)
                .spawn()
                .context("controller")
        })
        .transpose()?;
    let t = attach(&dep, secs);
    let plant_u = wait_usage(&mut plant);
    let ctrl_u = ctrl.as_mut().map(wait_usage).unwrap_or_default();
    let (cpu1, rss) = self_usage();
    let _ = deployment::remove_if_idle(&dep);
    let t = t?;
    let floor = &t.metrics[monitor::timing::FLOOR].hist;
    Ok(LoopRun {
        mode: mode.to_string(),
        s2a: t.metrics[monitor::timing::S2A].hist.clone(),
        wake: t.metrics[monitor::timing::WAKEUP].hist.clone(),
        floor: floor.clone(),
        cycle: t.metrics[monitor::timing::CYCLE].hist.clone(),
        misses: t.misses.count,
        floor_overruns: floor.count_between(1_000_001, floor.high()),
        plant: plant_u,
        controller: ctrl_u,
        monitor_cpu_s: cpu1 - cpu0,
        monitor_rss_kb: rss,
        seconds: secs,
    })
}

use std::os::unix::process::CommandExt;

/// The whole benchmark; returns the markdown report and the same figures as JSON.
pub fn run(
    cycles: u64,
    scenario: &Path,
    attach: &dyn Fn(&str, f64) -> Result<monitor::timing::Timing>,
) -> Result<(String, serde_json::Value)> {
    let m = measure(cycles, scenario, attach)?;
    Ok((bench_md(&m, scenario), bench_json(&m, cycles)))
}

/// What one bench run measured: the floors' rows, the loop in each wait mode, the plant alone,
/// the lockstep speed.
struct Measured {
    rows: Vec<Row>,
    loops: Vec<LoopRun>,
    alone: LoopRun,
    lockstep_x: f64,
}

impl Measured {
    /// The ping-pong row whose name contains `name`.
    fn row(&self, name: &str) -> &Histogram<u64> {
        self.rows
            .iter()
            .find(|r| r.name.contains(name))
            .map(|r| &r.h)
            .expect("row")
    }
}

/// Runs the floors, the loop in each wait mode and the plant alone, then the lockstep.
fn measure(
    cycles: u64,
    scenario: &Path,
    attach: &dyn Fn(&str, f64) -> Result<monitor::timing::Timing>,
) -> Result<Measured> {
    let mut rows: Vec<Row> = Vec::new();
    for mode in ["iox-poll", "iox-event", "uds"] {
        eprintln!("monitor bench: ping-pong {mode}, {cycles} cycles");
        let h = ping_pong(mode, cycles)?;
        rows.push(Row {
            name: format!("ping-pong {mode} (round trip)"),
            h,
        });
    }
    eprintln!("monitor bench: timer floor, {cycles} cycles");
    rows.push(Row {
        name: "timer floor (wake-up, FIFO 80)".into(),
        h: timer_floor(cycles),
    });
    let mut loops = Vec::new();
    for mode in ["event", "sleep-poll", "poll"] {
        eprintln!("monitor bench: full loop, wait = {mode}, {cycles} cycles");
        loops.push(full_loop(scenario, mode, cycles, true, attach)?);
    }
    eprintln!("monitor bench: plant alone (no controller), wait = event, {cycles} cycles");
    let alone = full_loop(scenario, "event", cycles, false, attach)?;
    // Lockstep speed and allocations are measured elsewhere; the lockstep speed here too.
    let p = monitor::scenario::prepare(scenario)?;
    let t0 = std::time::Instant::now();
    let run = monitor::study::lockstep::run(&p);
    let lockstep_x = run.cycles as f64 * PERIOD_S / t0.elapsed().as_secs_f64();
    Ok(Measured {
        rows,
        loops,
        alone,
        lockstep_x,
    })
}

/// The bench's markdown: the latency table, the loop against its floors, the plant alone, the
/// lockstep speed.
fn bench_md(m: &Measured, scenario: &Path) -> String {
    let Measured {
        rows,
        loops,
        alone,
        lockstep_x,
    } = m;
    let mut md = String::new();
    use std::fmt::Write as _;
    let _ = writeln!(
        md,
        "| measurement | count | p50 µs | p99 µs | p99.9 µs | max µs |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|");
    let loop_rows = loops.iter().flat_map(|l| {
        [
            (format!("loop wait={}: sensor-to-actuator", l.mode), &l.s2a),
            (format!("loop wait={}: controller cycle", l.mode), &l.cycle),
        ]
    });
    for (name, h) in rows.iter().map(|r| (r.name.clone(), &r.h)).chain(loop_rows) {
        let _ = writeln!(
            md,
            "| {name} | {} | {:.1} | {:.1} | {:.1} | {:.1} |",
            h.len(),
            us(h, 0.5),
            us(h, 0.99),
            us(h, 0.999),
            h.max() as f64 / 1e3
        );
    }
    let (ev, uds) = (m.row("iox-event"), m.row("uds"));
    let _ = writeln!(md, "\n| loop wait mode | s2a p50 / iox-event ping-pong p50 (target ≤ 2) | s2a p99 / uds ping-pong p99 (target ≤ 1) | deadline misses | timer-floor overruns > 1 ms (same run) | CPU % of one core: plant / controller / monitor | total (target ≤ 15 %) | peak RSS MiB: plant / controller / monitor |");
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|");
    for l in loops {
        let cpu = |u: f64| 100.0 * u / l.seconds;
        let total = cpu(l.plant.cpu_s) + cpu(l.controller.cpu_s);
        let _ = writeln!(
            md,
            "| {} | {:.2} | {:.2} | {} | {} | {:.1} / {:.1} / {:.1} | {:.1} (plant + controller) | {:.1} / {:.1} / {:.1} |",
            l.mode,
            us(&l.s2a, 0.5) / us(ev, 0.5),
            us(&l.s2a, 0.99) / us(uds, 0.99),
            l.misses,
            l.floor_overruns,
            cpu(l.plant.cpu_s),
            cpu(l.controller.cpu_s),
            cpu(l.monitor_cpu_s),
            total,
            l.plant.max_rss_kb as f64 / 1024.0,
            l.controller.max_rss_kb as f64 / 1024.0,
            l.monitor_rss_kb as f64 / 1024.0
        );
    }
    let _ = writeln!(
        md,
        "\n| plant alone (no controller, wait = event) | wake-up p50 µs | wake-up p99 µs | timer-floor p99 µs (same run) | target: p99 ≤ 2 × floor p99 or floor p99 + 200 µs |\n|---|---|---|---|---|\n| {} cycles | {:.1} | {:.1} | {:.1} | {} |",
        alone.wake.len(),
        us(&alone.wake, 0.5),
        us(&alone.wake, 0.99),
        us(&alone.floor, 0.99),
        if us(&alone.wake, 0.99) <= (2.0 * us(&alone.floor, 0.99)).max(us(&alone.floor, 0.99) + 200.0) { "met" } else { "missed" }
    );
    let _ = writeln!(
        md,
        "\nLockstep speed of `{}`: {:.0}× real time (target ≥ 500×).",
        scenario.display(),
        lockstep_x
    );
    md
}

/// The bench's JSON: the same figures, machine-readable.
fn bench_json(m: &Measured, cycles: u64) -> serde_json::Value {
    let Measured {
        rows,
        loops,
        alone,
        lockstep_x,
    } = m;
    let fig = |h: &Histogram<u64>| serde_json::json!({"p50_us": us(h, 0.5), "p99_us": us(h, 0.99), "p999_us": us(h, 0.999), "max_us": h.max() as f64 / 1e3, "count": h.len()});
    let transports = [
        ("iox-poll", "iox-poll"),
        ("iox-event", "iox-event"),
        ("uds", "uds"),
    ];
    let pingpong: Vec<serde_json::Value> = transports
        .iter()
        .map(|(t, key)| {
            let mut v = fig(m.row(key));
            v["transport"] = serde_json::json!(t);
            v
        })
        .collect();
    let floor_row = rows
        .iter()
        .find(|r| r.name.starts_with("timer floor"))
        .map(|r| &r.h)
        .expect("row");
    let loops_json: Vec<serde_json::Value> = loops
        .iter()
        .map(|l| {
            let cpu = |u: f64| 100.0 * u / l.seconds;
            serde_json::json!({
                "wait": l.mode,
                "s2a_p50_us": us(&l.s2a, 0.5),
                "s2a_p99_us": us(&l.s2a, 0.99),
                "s2a_p999_us": us(&l.s2a, 0.999),
                "s2a_max_us": l.s2a.max() as f64 / 1e3,
                "wakeup_p99_us": us(&l.wake, 0.99),
                "deadline_misses": l.misses,
                "timer_floor_overruns": l.floor_overruns,
                "timer_floor_p99_us": us(&l.floor, 0.99),
                "cpu_percent": cpu(l.plant.cpu_s) + cpu(l.controller.cpu_s),
                "cpu_percent_plant": cpu(l.plant.cpu_s),
                "cpu_percent_controller": cpu(l.controller.cpu_s),
                "cycles": l.s2a.len(),
            })
        })
        .collect();
    let json = serde_json::json!({
        "cycles": cycles,
        "pingpong": pingpong,
        "timer_floor": {
            "p50_us": us(floor_row, 0.5),
            "p99_us": us(floor_row, 0.99),
            "p999_us": us(floor_row, 0.999),
            "max_us": floor_row.max() as f64 / 1e3,
            "overruns_1ms": floor_row.count_between(1_000_001, floor_row.high()),
        },
        "loops": loops_json,
        "plant_alone": {
            "wakeup_p50_us": us(&alone.wake, 0.5),
            "wakeup_p99_us": us(&alone.wake, 0.99),
            "timer_floor_p99_us": us(&alone.floor, 0.99),
            "deadline_misses": alone.misses,
            "timer_floor_overruns": alone.floor_overruns,
            "cycles": alone.wake.len(),
        },
        "lockstep_x_real_time": lockstep_x,
    });
    json
}

/// `monitor bench`: the attach it runs per wait mode, around [`bench::run`].
pub fn bench_cmd(
    cycles: u64,
    scenario: &Path,
    out: Option<&Path>,
    json: Option<&Path>,
) -> Result<()> {
    if !(100..=1_000_000).contains(&cycles) {
        bail!("--cycles must be 100..=1000000");
    }
    let plant_fifo = monitor::scenario::prepare(scenario)?
        .file
        .rt()
        .plant
        .fifo_priority;
    let tmp = std::env::temp_dir().join(format!("ramp-bench-attach-{}", std::process::id()));
    let attach_fn = |dep: &str, secs: f64| -> Result<Timing> {
        let a = AttachArgs {
            print: false,
            dep: dep.to_string(),
            out: tmp.clone(),
            duration: Some(secs),
            floor: RtConfig {
                fifo_priority: plant_fifo,
                timer_slack_ns: Some(1),
                ..Default::default()
            },
            no_plots: true,
            scenario: "bench".into(),
            judge_after_s: 0.5,
            budget_us: 1000.0,
            wait_plant_s: 30.0,
            extra_setup: vec![],
            record: false,
            scenario_file: None,
            foxglove: None,
        };
        attach(&a, Launcher::default()).map(|x| x.timing)
    };
    let t0 = std::time::Instant::now();
    let (md, figures) = run(cycles, scenario, &attach_fn)?;
    if let Some(j) = json {
        std::fs::write(j, serde_json::to_string_pretty(&figures)?)
            .with_context(|| format!("writing {}", j.display()))?;
    }
    let _ = std::fs::remove_dir_all(&tmp);
    let header = format!(
        "`monitor bench --cycles {cycles} --scenario {}` on {} ({} s)\n\n",
        scenario.display(),
        rt::machine_summary()
            .iter()
            .map(|(k, v)| format!("{k}: {v}"))
            .collect::<Vec<_>>()
            .join(", "),
        t0.elapsed().as_secs()
    );
    print!("{header}{md}");
    if let Some(o) = out {
        std::fs::write(o, format!("{header}{md}"))?;
    }
    Ok(())
}
