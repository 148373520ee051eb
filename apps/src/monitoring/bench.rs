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
use std::cell::RefCell;
use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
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

/// Peak memory of a finished child (wait4's rusage).
fn wait_rss_kb(child: &mut std::process::Child) -> i64 {
    let mut status = 0;
    // SAFETY: rusage is plain data written by the kernel; the pid is our own child.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    let r = unsafe { libc::wait4(child.id() as i32, &mut status, 0, &mut ru) };
    if r <= 0 {
        return 0;
    }
    ru.ru_maxrss
}

/// CPU time process `pid` (0: this one) has used so far, in seconds, from its CPU-time clock
/// (all its threads, nanosecond resolution); `None` once it is gone.
fn cpu_time_s(pid: u32) -> Option<f64> {
    let mut clock: libc::clockid_t = 0;
    // SAFETY: both calls write plain data the kernel owns the layout of.
    if unsafe { libc::clock_getcpuclockid(pid as libc::pid_t, &mut clock) } != 0 {
        return None;
    }
    let mut ts: libc::timespec = unsafe { std::mem::zeroed() };
    if unsafe { libc::clock_gettime(clock, &mut ts) } != 0 {
        return None;
    }
    Some(ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9)
}

/// CPU time of the plant, the controller and this monitor at one moment.
#[derive(Debug, Clone, Copy, Default)]
struct CpuMark {
    plant: f64,
    controller: f64,
    monitor: f64,
}

impl CpuMark {
    fn now(plant: u32, controller: Option<u32>) -> Self {
        CpuMark {
            plant: cpu_time_s(plant).unwrap_or(0.0),
            controller: controller.and_then(cpu_time_s).unwrap_or(0.0),
            monitor: cpu_time_s(0).unwrap_or(0.0),
        }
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
    /// Cycles the attach joined, the first one's k, and how many of them had no command.
    pub joined: u64,
    pub first_k: Option<u64>,
    pub never_answered: u64,
    /// CPU seconds each process used over the measured cycles (not its start-up).
    pub plant_cpu_s: f64,
    pub controller_cpu_s: f64,
    pub monitor_cpu_s: f64,
    pub plant_rss_kb: i64,
    pub controller_rss_kb: i64,
    pub monitor_rss_kb: i64,
    /// Length of the measured window, s: the plant's ticks between the two CPU readings.
    pub seconds: f64,
}

fn self_rss_kb() -> i64 {
    // SAFETY: rusage is plain data written by the kernel.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut ru) };
    ru.ru_maxrss
}

/// Starts the plant (and the controller once the plant's ports exist) of a bench loop.
fn spawn_loop(
    bin: &Path,
    cfg: &str,
    dep: &str,
    dur: &str,
    mode: &str,
    with_controller: bool,
) -> Result<(Child, Option<Child>)> {
    let mut plant = Command::new(bin.join("plant"))
        .args([
            "run",
            "--config",
            cfg,
            "--deployment",
            dep,
            "--wait-controller",
            // Alone: the plant waits 0.4 s for a controller that never comes, then ticks.
            if with_controller { "10" } else { "0.4" },
            "--duration",
            dur,
            "--wait",
            mode,
        ])
        .stderr(Stdio::null())
        .process_group(0)
        .spawn()
        .context("plant")?;
    // The controller starts once the plant's ports exist, as `monitor run` starts them.
    if with_controller {
        super::launch::wait_for_plant_ports(dep, || plant.try_wait().ok().flatten().is_some());
    }
    let ctrl = with_controller
        .then(|| {
            Command::new(bin.join("controller"))
                .args(["run", "--config", cfg, "--deployment", dep, "--wait", mode])
                .stderr(Stdio::null())
                .process_group(0)
                .spawn()
                .context("controller")
        })
        .transpose()?;
    Ok((plant, ctrl))
}

/// The bench's attach: a deployment, the seconds of cycles to measure, and the launcher that
/// starts the processes once the subscribers exist and is told the plant's latest k.
pub type AttachFn<'f> = dyn Fn(&str, f64, Launcher<'_>) -> Result<Timing> + 'f;

/// (c): plant + controller with `mode`, attached by this process for `cycles`. The processes
/// are started from the attach's `on_ready`, once its subscribers exist, so the attach sees the
/// loop from its first tick whatever the machine's load (started beside it, a loaded clean-clone
/// CI run once joined 191 of 300 cycles in). CPU time is read from each process's CPU-time clock
/// at the first cycle the attach sees and when it has its `cycles`, so start-up and the plant's
/// half second beyond the window are not in the percentage.
pub fn full_loop(
    scenario: &Path,
    mode: &str,
    cycles: u64,
    with_controller: bool,
    attach: &AttachFn<'_>,
) -> Result<LoopRun> {
    let bin = std::env::current_exe()?
        .parent()
        .map(Path::to_path_buf)
        .ok_or_else(|| anyhow!("no bin dir"))?;
    let dep = format!("benchloop{}", std::process::id());
    let secs = cycles as f64 * PERIOD_S;
    let cfg = scenario.to_string_lossy().to_string();
    // The plant runs half a second longer than the measurement, so the attach's window of
    // `cycles` from the first it sees ends before the plant does.
    let dur = format!("{}", secs + 0.5);
    let children: RefCell<Option<(Child, Option<Child>)>> = RefCell::new(None);
    let spawn = || -> Result<()> {
        *children.borrow_mut() = Some(spawn_loop(&bin, &cfg, &dep, &dur, mode, with_controller)?);
        Ok(())
    };
    let current_k = Arc::new(AtomicU64::new(0));
    let done = AtomicBool::new(false);
    let pids = std::sync::OnceLock::<(u32, Option<u32>)>::new();
    let (t, start, end) = std::thread::scope(|s| {
        // The first reading: once the plant's first cycles are seen.
        let first = s.spawn(|| {
            while current_k.load(Ordering::Relaxed) == 0 && !done.load(Ordering::Relaxed) {
                std::thread::sleep(Duration::from_micros(200));
            }
            let (p, c) = *pids.get()?;
            Some((current_k.load(Ordering::Relaxed), CpuMark::now(p, c)))
        });
        let on_ready = || -> Result<()> {
            spawn()?;
            if let Some((p, c)) = children.borrow().as_ref() {
                let _ = pids.set((p.id(), c.as_ref().map(Child::id)));
            }
            Ok(())
        };
        let launcher = Launcher {
            current_k: Some(current_k.clone()),
            on_ready: Some(Box::new(on_ready)),
            ..Default::default()
        };
        let t = attach(&dep, secs, launcher);
        let end = pids
            .get()
            .map(|&(p, c)| (current_k.load(Ordering::Relaxed), CpuMark::now(p, c)));
        done.store(true, Ordering::Relaxed);
        (t, first.join().ok().flatten(), end)
    });
    let (plant_rss_kb, controller_rss_kb) = match children.into_inner() {
        Some((mut p, c)) => (
            wait_rss_kb(&mut p),
            c.map_or(0, |mut c| wait_rss_kb(&mut c)),
        ),
        None => (0, 0),
    };
    let _ = deployment::remove_if_idle(&dep);
    let t = t?;
    let ((k0, c0), (k1, c1)) = start
        .zip(end)
        .ok_or_else(|| anyhow!("the bench's loop (wait = {mode}) gave no cycle"))?;
    let floor = &t.metrics[monitor::timing::FLOOR].hist;
    Ok(LoopRun {
        mode: mode.to_string(),
        s2a: t.metrics[monitor::timing::S2A].hist.clone(),
        wake: t.metrics[monitor::timing::WAKEUP].hist.clone(),
        floor: floor.clone(),
        cycle: t.metrics[monitor::timing::CYCLE].hist.clone(),
        misses: t.misses.count,
        floor_overruns: floor.count_between(1_000_001, floor.high()),
        joined: t.cycles,
        first_k: t.first_k,
        never_answered: t.never_answered,
        plant_cpu_s: c1.plant - c0.plant,
        controller_cpu_s: c1.controller - c0.controller,
        monitor_cpu_s: c1.monitor - c0.monitor,
        plant_rss_kb,
        controller_rss_kb,
        monitor_rss_kb: self_rss_kb(),
        seconds: (k1.saturating_sub(k0).max(1)) as f64 * PERIOD_S,
    })
}

/// The whole benchmark; returns the markdown report and the same figures as JSON.
pub fn run(
    cycles: u64,
    scenario: &Path,
    attach: &AttachFn<'_>,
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
fn measure(cycles: u64, scenario: &Path, attach: &AttachFn<'_>) -> Result<Measured> {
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
        let total = cpu(l.plant_cpu_s) + cpu(l.controller_cpu_s);
        let _ = writeln!(
            md,
            "| {} | {:.2} | {:.2} | {} | {} | {:.1} / {:.1} / {:.1} | {:.1} (plant + controller) | {:.1} / {:.1} / {:.1} |",
            l.mode,
            us(&l.s2a, 0.5) / us(ev, 0.5),
            us(&l.s2a, 0.99) / us(uds, 0.99),
            l.misses,
            l.floor_overruns,
            cpu(l.plant_cpu_s),
            cpu(l.controller_cpu_s),
            cpu(l.monitor_cpu_s),
            total,
            l.plant_rss_kb as f64 / 1024.0,
            l.controller_rss_kb as f64 / 1024.0,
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
                "cpu_percent": cpu(l.plant_cpu_s) + cpu(l.controller_cpu_s),
                "cpu_percent_plant": cpu(l.plant_cpu_s),
                "cpu_percent_controller": cpu(l.controller_cpu_s),
                "cycles": l.s2a.len(),
                "joined_cycles": l.joined,
                "first_k": l.first_k,
                "never_answered": l.never_answered,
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
            "joined_cycles": alone.joined,
            "first_k": alone.first_k,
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
    let attach_fn = |dep: &str, secs: f64, launcher: Launcher<'_>| -> Result<Timing> {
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
        attach(&a, launcher).map(|x| x.timing)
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
