//! `monitor attach`, and the attach inside `monitor run` and `monitor bench`: joins a running
//! loop's four streams into cycles in k order, shows them live, judges its peers' liveness
//! ([`monitor::liveness`]), records, and writes the report. The decisions are the monitor
//! library's (join, liveness, events, signals, report); this is their wiring to the ports.

use super::dashboard;
use super::offline::{setup_block, write_reports};
use anyhow::{anyhow, bail, Context, Result};
use monitor::events::EventLog;
use monitor::join::{Cycle, CycleJoiner};
use monitor::liveness::{Liveness, NodeState, Peer, Verdict};
use monitor::plots;
use monitor::recording::Recorder;
use monitor::report;
use monitor::signals::{self, SignalRow};
use monitor::sink::RowSink;
use monitor::timing::{Timing, FLOOR};
use protocol::{PERIOD_NS, PERIOD_S};
use rt::{self, RtConfig};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;
use transport::deployment::{self, PeerState};
use transport::ports::MonitorPorts;

/// `monitor attach`'s command line.
#[derive(clap::Args, Debug, Clone)]
pub struct AttachCli {
    #[arg(long, default_value = deployment::DEFAULT_DEPLOYMENT)]
    pub deployment: String,
    /// Output folder (default: runs/attach-<time>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Stop after this many seconds of cycles (default: when the plant stops, or SIGINT).
    #[arg(long)]
    pub duration: Option<f64>,
    /// SCHED_FIFO priority of the timer-floor thread (0: SCHED_OTHER).
    #[arg(long, default_value_t = 80)]
    pub floor_priority: i32,
    /// Give up (exit 2) if no plant publishes within this many seconds.
    #[arg(long, default_value_t = 30.0)]
    pub wait_plant: f64,
    /// Skip the PNG plots.
    #[arg(long)]
    pub no_plots: bool,
    /// The scenario the loop runs: stored in recording.mcap so `monitor replay` can rebuild
    /// the controller from the recording alone, and the source of the report's command budget
    /// and judging time (default: 1000 µs and 0.5 s).
    #[arg(long)]
    pub scenario: Option<PathBuf>,
}

/// `monitor attach`: attach until the plant ends (or dies, or SIGINT), report, clean up.
/// Exits 2 when a peer died or no plant came.
pub fn attach_cmd(c: AttachCli) -> Result<()> {
    let AttachCli {
        deployment,
        out,
        duration,
        floor_priority,
        wait_plant,
        no_plots,
        scenario,
    } = c;
    let out = out.unwrap_or_else(|| {
        PathBuf::from("runs").join(format!("attach-{}", super::offline::stamp()))
    });
    let floor = RtConfig {
        fifo_priority: (floor_priority > 0).then_some(floor_priority),
        timer_slack_ns: Some(1),
        ..Default::default()
    };
    // The verdicts use the loop's own budget and judging time when its scenario is
    // given; otherwise the defaults, and the report says so.
    let (budget_us, judge_after_s, note) = match &scenario {
        Some(p) => {
            let sc = monitor::scenario::prepare(p)?;
            (
                sc.budget_ns as f64 / 1e3,
                sc.file.judge_after_s,
                format!("attached; budget and judging from {}", p.display()),
            )
        }
        None => {
            let d = plant::config::SafetyConfig::default().budget_us as f64;
            (
                        d,
                        ::scenario::default_judge_after(),
                        format!("attached: the budget shown is the default {d} µs (--scenario gives the loop's own)"),
                    )
        }
    };
    rt::install_stop_handler();
    let dep = deployment.clone();
    let r = attach(
        &AttachArgs {
            print: true,
            dep: deployment,
            out,
            duration,
            floor,
            no_plots,
            scenario: "attached run".into(),
            judge_after_s,
            budget_us,
            wait_plant_s: wait_plant,
            extra_setup: vec![("note".into(), note)],
            record: true,
            scenario_file: scenario,
        },
        None,
        None,
        None,
    );
    // The last one out removes the deployment's files (a no-op while a node lives).
    let _ = deployment::remove_if_idle(&dep);
    match r {
        Ok(Attached {
            failed: Some(f), ..
        }) => {
            eprintln!("monitor: {f}");
            std::process::exit(2);
        }
        r => r.map(|_| ()),
    }
}

/// What an attach is asked to do.
pub struct AttachArgs {
    /// Print the report to stdout at the end.
    pub print: bool,
    pub dep: String,
    pub out: PathBuf,
    pub duration: Option<f64>,
    pub floor: RtConfig,
    pub no_plots: bool,
    pub scenario: String,
    pub judge_after_s: f64,
    /// The plant's command budget, µs (the report's verdicts use it).
    pub budget_us: f64,
    /// How long to wait for a plant before giving up.
    pub wait_plant_s: f64,
    pub extra_setup: Vec<(String, String)>,
    /// Write `recording.mcap`, with this scenario file stored in it when given.
    pub record: bool,
    pub scenario_file: Option<PathBuf>,
}

/// The cyclictest-like timer floor: absolute clock_nanosleep at 1 ms, wake-up latency recorded.
/// Latencies go to the main loop through a bounded channel (a full channel drops the value and
/// counts it rather than block the timer thread).
fn timer_floor(
    cfg: RtConfig,
    stop: Arc<AtomicBool>,
    tx: std::sync::mpsc::SyncSender<(u64, u64)>,
) -> (u64, String) {
    let rep = rt::apply(&cfg);
    let mut dropped = 0u64;
    rt::timer_floor(PERIOD_NS, |k, lat| {
        if tx.try_send((k, lat)).is_err() {
            dropped += 1;
        }
        !stop.load(Ordering::Relaxed)
    });
    (dropped, rep.summary())
}

/// How an attached run ended.
pub struct Attached {
    pub timing: Timing,
    pub events: EventLog,
    /// A peer died (or a launched child failed): the run is reported, and the command fails.
    pub failed: Option<String>,
}

/// A check the launcher runs every loop: a child that failed, as (who, how).
pub type Watch<'a> = Box<dyn FnMut() -> Option<(String, String)> + 'a>;

/// Joins samples, commands, telemetry and truth into cycles in k order ([`CycleJoiner`]) until
/// the run ends; writes the report. Ends when the plant stops, dies (noticed within about
/// 100 ms by its node), on SIGINT/SIGTERM, after `duration`, or when `watch` reports a failure.
pub fn attach(
    a: &AttachArgs,
    current_k: Option<Arc<AtomicU64>>,
    on_ready: Option<Box<dyn FnOnce() -> Result<()> + '_>>,
    mut watch: Option<Watch<'_>>,
) -> Result<Attached> {
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let dep = &a.dep;
    let ports = MonitorPorts::open(dep)?;
    // Subscribers exist: now the loop may start (launcher), so not one cycle goes unseen.
    if let Some(f) = on_ready {
        f()?;
    }
    let stop_floor = Arc::new(AtomicBool::new(false));
    let (floor_tx, floor_rx) = std::sync::mpsc::sync_channel::<(u64, u64)>(65_536);
    let floor = {
        let (cfg, stop) = (a.floor.clone(), stop_floor.clone());
        std::thread::Builder::new()
            .name("timer-floor".into())
            .spawn(move || timer_floor(cfg, stop, floor_tx))?
    };

    let start_wall = std::time::SystemTime::now();
    let start = rt::now_ns();
    let wall_ns = start_wall
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as i128)
        .unwrap_or(0);
    let rec_path = a.out.join("recording.mcap");
    let mut rec_failed: Option<String> = None;
    let mut rec = if a.record {
        let text = match &a.scenario_file {
            Some(p) => Some((
                p.display().to_string(),
                std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?,
            )),
            None => None,
        };
        let sc = text.as_ref().map(|(p, t)| (p.as_str(), t.as_str()));
        Some(Recorder::create(&rec_path, wall_ns - start as i128, sc)?)
    } else {
        None
    };
    // A recording that fails stops recording, never the run; the report says so.
    macro_rules! record {
        ($call:ident, $x:expr) => {
            if let Some(r) = rec.as_mut() {
                if let Err(e) = r.$call($x) {
                    rec_failed = Some(e.to_string());
                    rec = None;
                }
            }
        };
    }
    let tty = std::io::stdout().is_terminal() && std::env::var_os("RAMP_PLAIN").is_none();
    let mut dash = if tty && a.print {
        dashboard::Dashboard::new(&format!(
            "ramp monitor: {} (deployment {})",
            a.scenario, dep
        ))
    } else {
        None
    };
    let mut timing = Timing::default();
    let mut joiner = CycleJoiner::default();
    let mut events = EventLog::default();
    // What the report needs, kept with constant memory (issue 14): rows stream to signals.csv,
    // tracking accumulates, plots keep a min/max envelope.
    let csv_file = std::fs::File::create(a.out.join("signals.csv")).context("signals.csv")?;
    let mut sink = RowSink::new(std::io::BufWriter::new(csv_file), a.judge_after_s);
    let mut live = Liveness::new(start);
    let mut last_live = start;
    let mut last_plain = start;
    let mut first_t: Option<f64> = None;
    let mut failed: Option<String> = None;
    let mut sched: Vec<(String, String)> = Vec::new();
    let mut ending = false;
    let mut done = false;
    let mut grace = 0u32;
    let take = |c: Cycle,
                timing: &mut Timing,
                events: &mut EventLog,
                sink: &mut RowSink<std::io::BufWriter<std::fs::File>>,
                sched: &mut Vec<(String, String)>,
                first_t: &mut Option<f64>| {
        let g = &c.truth;
        timing.add_cycle(g, c.telemetry.as_ref(), c.command.map(|x| x.send_ns));
        let t = timing.t_of(g.t_k_ns, g.k);
        if first_t.is_none() {
            *first_t = Some(t);
            // Scheduling as applied, read from the kernel while the processes run.
            for (who, pid) in deployment_pids(dep) {
                sched.push((format!("{who} scheduling"), rt::proc_sched(pid)));
            }
        }
        events.see(&c, t);
        sink.push(signals::row_of(&c, t), events);
    };
    let node_state = |peer: Peer| -> Result<NodeState> {
        Ok(match deployment::peer_state(dep, peer.node_name())? {
            PeerState::Alive => NodeState::Alive,
            PeerState::Dead => NodeState::Dead,
            PeerState::Absent => NodeState::Absent,
        })
    };
    while !done {
        std::thread::sleep(Duration::from_millis(5));
        while let Ok((k, lat)) = floor_rx.try_recv() {
            timing.metrics[FLOOR].record(k as f64 * PERIOD_S, lat);
        }
        // Samples and commands first: each precedes its cycle's truth and telemetry.
        while let Ok(Some(s)) = ports.samples.receive() {
            timing.seq[0].see(s.k);
            joiner.push_sample(&s);
            record!(sample, &s);
        }
        while let Ok(Some(c)) = ports.commands.receive() {
            timing.seq[1].see(c.k);
            joiner.push_command(&c);
            record!(command, &c);
        }
        let now = rt::now_ns();
        while let Ok(Some(t)) = ports.telemetry.receive() {
            timing.seq[2].see(t.k);
            joiner.push_telemetry(&t);
            record!(telemetry, &t);
            live.telemetry(now);
        }
        while let Ok(Some(g)) = ports.truth.receive() {
            timing.seq[3].see(g.k);
            joiner.push_truth(&g);
            record!(truth, &g);
            live.truth(now, g.flags & protocol::flags::END_OF_RUN != 0);
            if let Some(ck) = &current_k {
                ck.store(g.k, Ordering::Relaxed);
            }
        }
        // Once, at each peer's first message: is its node visible in this domain (not through
        // a tunnel's mirror)? That decides how its silence is judged.
        while let Some(peer) = live.first_look_due() {
            live.first_look(peer, node_state(peer)?);
        }
        while let Some(c) = joiner.pop() {
            take(
                c,
                &mut timing,
                &mut events,
                &mut sink,
                &mut sched,
                &mut first_t,
            );
            if let (Some(d), Some(f)) = (a.duration, first_t) {
                if timing.last_k as f64 * protocol::PERIOD_S - f >= d {
                    ending = true;
                }
            }
        }
        // Liveness, asked only after 100 ms of silence (it lists the deployment's nodes).
        if let Some(peer) = (!ending).then(|| live.check_due(now)).flatten() {
            match live.judge(now, peer, node_state(peer)?) {
                Verdict::Quiet => {}
                Verdict::PlantEnded => ending = true,
                Verdict::PlantDied(how) => {
                    events.death("plant", how);
                    failed = Some(format!(
                        "the plant died (last cycle k = {}): {how}",
                        timing.last_k
                    ));
                    ending = true;
                }
                Verdict::ControllerGone(how) => {
                    events.death("controller", how);
                    if a.print && dash.is_none() {
                        eprintln!(
                            "monitor: the controller is gone ({how}) after k = {}",
                            timing.last_k
                        );
                    }
                }
            }
        }
        if !ending {
            if let Some((who, how)) = watch.as_mut().and_then(|w| w()) {
                events.death(&who, &how);
                failed = Some(format!("{who} {how}"));
                ending = true;
            }
        }
        if !ending && live.no_plant_within(now, (a.wait_plant_s * 1e9) as u64) {
            failed = Some(format!(
                "no plant in deployment {dep:?} within {} s",
                a.wait_plant_s
            ));
            ending = true;
        }
        ending |= rt::stop_requested();
        // After the end, keep draining 50 ms so the last commands and telemetry are counted.
        if ending {
            grace += 1;
            if grace > 10 {
                done = true;
            }
        }
        if now - last_live > 250_000_000 {
            last_live = now;
            match dash.as_mut() {
                Some(d) => d.draw(&timing, sink.last.as_ref(), (now - start) as f64 * 1e-9),
                None if a.print && now - last_plain > 500_000_000 => {
                    last_plain = now;
                    live_line(&timing, sink.last.as_ref());
                }
                None => {}
            }
        }
    }
    for c in joiner.flush() {
        take(
            c,
            &mut timing,
            &mut events,
            &mut sink,
            &mut sched,
            &mut first_t,
        );
    }
    events.close();
    stop_floor.store(true, Ordering::Relaxed);
    let (floor_dropped, floor_sched) = floor
        .join()
        .map_err(|_| anyhow!("timer-floor thread panicked"))?;
    while let Ok((k, lat)) = floor_rx.try_recv() {
        timing.metrics[FLOOR].record(k as f64 * PERIOD_S, lat);
    }
    drop(dash);

    // Report.
    let mut setup = setup_block(&a.extra_setup);
    if let Some(f) = deployment::domain_file() {
        setup.push(("iceoryx2 domain".into(), f.display().to_string()));
    }
    setup.extend(sched);
    setup.push((
        "monitor timer floor".into(),
        if floor_dropped > 0 {
            format!("{floor_sched} ({floor_dropped} samples dropped)")
        } else {
            floor_sched
        },
    ));
    setup.push(("deployment".into(), dep.clone()));
    if let Some(r) = rec.take() {
        match r.finish_with(&events) {
            Ok(n) => {
                let mb = std::fs::metadata(&rec_path).map(|m| m.len()).unwrap_or(0) as f64 / 1e6;
                setup.push((
                    "recording".into(),
                    format!("recording.mcap: {n} messages, {mb:.1} MB"),
                ));
            }
            Err(e) => rec_failed = Some(e.to_string()),
        }
    }
    if let Some(e) = &rec_failed {
        setup.push(("recording".into(), format!("FAILED, incomplete: {e}")));
    }
    setup.push(("join".into(), joiner.stats.describe()));
    let changes: Vec<(u64, f64, String)> = events
        .changes
        .iter()
        .map(|c| (c.k, c.t, c.describe()))
        .collect();
    let ks: Vec<u64> = changes.iter().map(|c| c.0).collect();
    // Tracking is judged on the cycles with telemetry (the others have no q_ref); how many were
    // left out is in the join line of the setup block.
    let tracking = (sink.judged > 0).then(|| sink.acc.finish());
    let mut summary = report::summarize(&a.scenario, setup, &timing, changes, tracking);
    summary.budget_us = a.budget_us;
    summary.events = Some(events.clone());
    summary.failure = failed.clone();
    write_reports(&a.out, &summary)?;
    report::write_histograms(&a.out, &timing, start_wall)?;
    if let Some(w) = sink.csv.take() {
        if let Err(e) = w.finish() {
            sink.csv_err.get_or_insert(e.to_string());
        }
    }
    if let Some(e) = &sink.csv_err {
        bail!("signals.csv: {e}");
    }
    if !a.no_plots {
        let marks: Vec<f64> = ks.iter().map(|k| *k as f64 * PERIOD_S).collect();
        plots::signal_plots(&a.out, &a.scenario, &sink.env.rows(), &marks)
            .map_err(|e| anyhow!("plots: {e}"))?;
        plots::timing_plots(&a.out, &a.scenario, &timing, &marks)
            .map_err(|e| anyhow!("plots: {e}"))?;
    }
    if a.print {
        print!("{}", report::report_txt(&summary));
        println!("report in {}", a.out.display());
    }
    Ok(Attached {
        timing,
        events,
        failed,
    })
}

/// Pids of this deployment's plant and controller, from the pid files they write into the
/// deployment's directory (never a scan of every process on the machine).
fn deployment_pids(dep: &str) -> Vec<(String, i32)> {
    ["plant", "controller"]
        .iter()
        .filter_map(|who| {
            let p = deployment::pid_file(dep, who);
            let pid = std::fs::read_to_string(p).ok()?.trim().parse().ok()?;
            Some((who.to_string(), pid))
        })
        .collect()
}

fn live_line(t: &Timing, row: Option<&SignalRow>) {
    let m = |i: usize| {
        let x = &t.metrics[i];
        if x.hist.is_empty() {
            "-".to_string()
        } else {
            format!(
                "{:.0}/{:.0}/{:.0}/{:.0}",
                x.us(0.5),
                x.us(0.99),
                x.us(0.999),
                x.hist.max() as f64 / 1e3
            )
        }
    };
    let track = row
        .map(|r| {
            format!(
                "e=[{:+.4},{:+.4}] M̄11={:.2} (M11 {:.2})",
                r.e()[0],
                r.e()[1],
                r.m_bar[0],
                r.m[0]
            )
        })
        .unwrap_or_default();
    let line = format!(
        "t={:6.2}s cycles={} misses={} | p50/p99/p99.9/max µs: s2a {} wake {} est {} cycle {} floor {} | {}",
        t.cycles as f64 * PERIOD_S,
        t.cycles,
        t.misses.count,
        m(1),
        m(0),
        m(2),
        m(3),
        m(5),
        track
    );
    eprintln!("{line}");
}
