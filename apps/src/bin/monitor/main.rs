//! The monitor process: the operator's tool. It observes and never controls.
//!
//! - `sim`: a scenario in lockstep (one process, deterministic);
//! - `attach`: join a running loop, live view, report;
//! - `run`: launch plant, controller and monitor as three processes for a scenario.

use anyhow::{anyhow, bail, Context, Result};
use clap::{Parser, Subcommand};
use monitor::events::EventLog;
use monitor::join::{Cycle, CycleJoiner};
use monitor::recording::Recorder;
use monitor::report::{self, Summary};
use monitor::signals::SignalRow;
use monitor::sink::RowSink;
use monitor::timing::{Timing, FLOOR};
use monitor::{lockstep, metrics, plots, scenario, signals};
use protocol::{Command, ParamOp, Sample, Telemetry, Truth};
use rt::{self, RtConfig};
use std::io::IsTerminal;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;
use transport::deployment::{self, PeerState, Role};

mod bench;
mod dashboard;

#[derive(Parser)]
#[command(
    name = "monitor",
    about = "Observe, simulate and launch the adaptive control loop (plant, controller, monitor over iceoryx2)"
)]
struct Cli {
    #[command(flatten)]
    domain: apps::DomainArgs,
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run a scenario in lockstep (plant + controller libraries in one process, deterministic).
    Sim {
        scenario: PathBuf,
        /// Output folder (default: runs/<scenario>-sim).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Skip the PNG plots.
        #[arg(long)]
        no_plots: bool,
    },
    /// Attach to a running plant and controller: live view, then a report.
    Attach {
        #[arg(long, default_value = deployment::DEFAULT_DEPLOYMENT)]
        deployment: String,
        /// Output folder (default: runs/attach-<time>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Stop after this many seconds of cycles (default: when the plant stops, or SIGINT).
        #[arg(long)]
        duration: Option<f64>,
        /// SCHED_FIFO priority of the timer-floor thread (0: SCHED_OTHER).
        #[arg(long, default_value_t = 80)]
        floor_priority: i32,
        /// Give up (exit 2) if no plant publishes within this many seconds.
        #[arg(long, default_value_t = 30.0)]
        wait_plant: f64,
        #[arg(long)]
        no_plots: bool,
        /// The scenario the loop runs, stored in recording.mcap so `monitor replay` can rebuild
        /// the controller from the recording alone.
        #[arg(long)]
        scenario: Option<PathBuf>,
    },
    /// Replays a report folder's recording.mcap through the controller library and compares
    /// every recorded command bit for bit; exits 1 on any difference or an incomplete recording.
    Replay {
        /// A report folder (with recording.mcap) or the .mcap file itself.
        dir: PathBuf,
        /// Use this scenario instead of the one stored in the recording.
        #[arg(long)]
        scenario: Option<PathBuf>,
    },
    /// Lockstep study: the paper's three scenarios × noise (none, hp30, w30) × controllers × seeds,
    /// written as a markdown table with figures (RESULTS.md).
    Results {
        /// Seeds per case.
        #[arg(long, default_value_t = 10)]
        seeds: u64,
        /// Where the table goes.
        #[arg(long, default_value = "RESULTS.md")]
        out: PathBuf,
        /// Where the figures go (linked from the table relative to it).
        #[arg(long, default_value = "docs/results")]
        figures: PathBuf,
        /// Folder with paper-{nominal,payload,initial-condition}-noisefree.toml.
        #[arg(long, default_value = "scenarios")]
        scenarios: PathBuf,
        /// Shorten every run to this many seconds (for quick checks).
        #[arg(long)]
        duration: Option<f64>,
    },
    /// The loop against the machine's floor, side by side in one run: transport ping-pong
    /// (iceoryx2 poll and event, Unix datagram), timer floor, and the full loop per wait mode.
    Bench {
        /// Cycles per measurement.
        #[arg(long, default_value_t = 5000)]
        cycles: u64,
        #[arg(long, default_value = "scenarios/paper-payload-hp30.toml")]
        scenario: PathBuf,
        /// Also write the tables to this markdown file.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Also write the figures as JSON to this file.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Where a deployment's files live: its private root directory and shared-memory prefix.
    Paths {
        #[arg(long, default_value = deployment::DEFAULT_DEPLOYMENT)]
        deployment: String,
        /// Also write the deployment's iceoryx2 config file now (its processes write it when
        /// they start), so a tunnel or the iox2 CLI can be pointed at it before the loop runs.
        #[arg(long)]
        write_config: bool,
    },
    /// (internal) the echoing peer of `monitor bench`.
    #[command(hide = true)]
    BenchPeer {
        #[arg(long)]
        mode: String,
        #[arg(long, default_value = "bench")]
        deployment: String,
        #[arg(long)]
        sock: Option<PathBuf>,
        #[arg(long)]
        cycles: u64,
    },
    /// Launch plant, controller and monitor as three processes for a scenario, apply its
    /// timeline, and leave the report in DIR.
    Run {
        scenario: PathBuf,
        /// Output folder (default: runs/<scenario>-<time>).
        #[arg(long)]
        out: Option<PathBuf>,
        #[arg(long)]
        no_plots: bool,
    },
}

fn main() {
    let cli = Cli::parse();
    if let Err(e) = cli.domain.apply() {
        eprintln!("monitor: error: {e}");
        std::process::exit(1);
    }
    let r = match cli.cmd {
        Cmd::Sim {
            scenario,
            out,
            no_plots,
        } => sim(&scenario, out, no_plots),
        Cmd::Attach {
            deployment,
            out,
            duration,
            floor_priority,
            wait_plant,
            no_plots,
            scenario,
        } => {
            let out =
                out.unwrap_or_else(|| PathBuf::from("runs").join(format!("attach-{}", stamp())));
            let floor = RtConfig {
                fifo_priority: (floor_priority > 0).then_some(floor_priority),
                timer_slack_ns: Some(1),
                ..Default::default()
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
                    judge_after_s: 0.5,
                    budget_us: 1000.0,
                    wait_plant_s: wait_plant,
                    extra_setup: vec![(
                        "note".into(),
                        "attached: the budget shown is the default 1000 µs".into(),
                    )],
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
        Cmd::Run {
            scenario,
            out,
            no_plots,
        } => launch(&scenario, out, no_plots),
        Cmd::Paths {
            deployment,
            write_config,
        } => (if write_config {
            deployment::config(&deployment).map(|_| ())
        } else {
            Ok(())
        })
        .and_then(|_| deployment::prefix(&deployment))
        .map(|prefix| {
            println!("home {}", deployment::home_path().display());
            println!("root {}", deployment::root_path(&deployment));
            println!("prefix {prefix}");
            println!(
                "config {}",
                deployment::config_file_path(&deployment).display()
            );
        })
        .map_err(Into::into),
        Cmd::Replay { dir, scenario } => replay_cmd(&dir, scenario.as_deref()),
        Cmd::Results {
            seeds,
            out,
            figures,
            scenarios,
            duration,
        } => results(seeds, &out, &figures, &scenarios, duration),
        Cmd::Bench {
            cycles,
            scenario,
            out,
            json,
        } => bench_cmd(cycles, &scenario, out.as_deref(), json.as_deref()),
        Cmd::BenchPeer {
            mode,
            deployment,
            sock,
            cycles,
        } => bench::peer(&mode, &deployment, sock, cycles),
    };
    if let Err(e) = r {
        eprintln!("monitor: error: {e:#}");
        std::process::exit(1);
    }
}

fn stamp() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    // UTC yyyymmdd-hhmmss without a date crate: days from the civil calendar algorithm.
    let (d, s) = ((secs / 86400) as i64, secs % 86400);
    let z = d + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + if month <= 2 { 1 } else { 0 };
    format!(
        "{year:04}{month:02}{day:02}-{:02}{:02}{:02}",
        s / 3600,
        s / 60 % 60,
        s % 60
    )
}

fn sim(path: &Path, out: Option<PathBuf>, no_plots: bool) -> Result<()> {
    let p = scenario::prepare(path)?;
    let out = out.unwrap_or_else(|| PathBuf::from("runs").join(format!("{}-sim", p.name)));
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let t0 = std::time::Instant::now();
    let run = lockstep::run(&p);
    let wall = t0.elapsed().as_secs_f64();
    write_signals(&out, &run.rows)?;
    let ks: Vec<u64> = run.changes.iter().map(|c| c.0).collect();
    let s = metrics::tracking(&run.rows, p.file.judge_after_s, &ks, 0.004);
    println!(
        "scenario {} ({} cycles, lockstep {:.0}x real time)",
        p.name,
        run.cycles,
        run.cycles as f64 * 1e-3 / wall
    );
    print!("{}", report::tracking_txt(&s));
    let changes: Vec<(u64, f64, String)> = run
        .changes
        .iter()
        .map(|(k, i)| (*k, *k as f64 * 1e-3, format!("{:?}", p.timeline[*i].1.set)))
        .collect();
    let timing = Timing::default();
    let mut summary = report::summarize(&p.name, setup_block(&[]), &timing, changes, Some(s));
    summary.cycles = run.cycles;
    summary.duration_s = run.cycles as f64 * 1e-3;
    summary.metrics.clear();
    write_reports(&out, &summary)?;
    if !no_plots {
        let marks: Vec<f64> = ks.iter().map(|k| *k as f64 * 1e-3).collect();
        plots::signal_plots(&out, &p.name, &run.rows, &marks).map_err(|e| anyhow!("plots: {e}"))?;
    }
    println!("wrote {}", out.display());
    Ok(())
}

fn write_signals(out: &Path, rows: &[SignalRow]) -> Result<()> {
    let f = std::fs::File::create(out.join("signals.csv")).context("signals.csv")?;
    let mut w = std::io::BufWriter::new(f);
    signals::write_csv(&mut w, rows)?;
    Ok(())
}

fn write_reports(out: &Path, s: &Summary) -> Result<()> {
    std::fs::write(out.join("report.txt"), report::report_txt(s)).context("report.txt")?;
    std::fs::write(out.join("summary.json"), serde_json::to_string_pretty(s)?)
        .context("summary.json")?;
    Ok(())
}

/// Machine facts plus the scheduling of each process of the loop as the kernel reports it.
fn setup_block(extra: &[(String, String)]) -> Vec<(String, String)> {
    let mut v = rt::machine_summary();
    v.extend(extra.iter().cloned());
    v
}

/// Scheduling of a live process, read back from the kernel: policy, priority, affinity, locked memory.
fn proc_sched(pid: i32) -> String {
    // SAFETY: the calls take a pid and write only into locals.
    let pol = unsafe { libc::sched_getscheduler(pid) };
    let mut p = libc::sched_param { sched_priority: 0 };
    unsafe { libc::sched_getparam(pid, &mut p) };
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    let ok =
        unsafe { libc::sched_getaffinity(pid, std::mem::size_of::<libc::cpu_set_t>(), &mut set) }
            == 0;
    let cpus: Vec<String> = if ok {
        (0..64)
            .filter(|c| unsafe { libc::CPU_ISSET(*c, &set) })
            .map(|c| c.to_string())
            .collect()
    } else {
        vec![]
    };
    let vmlck = std::fs::read_to_string(format!("/proc/{pid}/status"))
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmLck:"))
                .map(|l| l[6..].trim().to_string())
        })
        .unwrap_or_else(|| "?".into());
    let name = rt::policy_name(pol);
    format!(
        "pid {pid}: {name} prio {} cpus [{}] locked {vmlck}",
        p.sched_priority,
        cpus.join(",")
    )
}

struct AttachArgs {
    /// Print the report to stdout at the end.
    print: bool,
    dep: String,
    out: PathBuf,
    duration: Option<f64>,
    floor: RtConfig,
    no_plots: bool,
    scenario: String,
    judge_after_s: f64,
    /// The plant's command budget, µs (the report's verdicts use it).
    budget_us: f64,
    /// How long to wait for a plant before giving up.
    wait_plant_s: f64,
    extra_setup: Vec<(String, String)>,
    /// Write `recording.mcap`, with this scenario file stored in it when given.
    record: bool,
    scenario_file: Option<PathBuf>,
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
    let t0 = rt::now_ns() + 1_000_000;
    let mut k = 0u64;
    let mut dropped = 0u64;
    while !stop.load(Ordering::Relaxed) {
        let target = t0 + k * 1_000_000;
        rt::sleep_until_ns(target);
        let lat = rt::now_ns().saturating_sub(target);
        if tx.try_send((k, lat)).is_err() {
            dropped += 1;
        }
        k += 1;
    }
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
type Watch<'a> = Box<dyn FnMut() -> Option<(String, String)> + 'a>;

/// How long a stream may be silent before the monitor asks whether its publisher lives.
const SILENCE_NS: u64 = 100 * protocol::PERIOD_NS;
/// Silence after which a peer whose node this domain never showed (a loop seen through a
/// tunnel) is taken as gone: the streams are all there is to go by.
const REMOTE_SILENCE_NS: u64 = 2000 * protocol::PERIOD_NS;

/// Joins samples, commands, telemetry and truth into cycles in k order ([`CycleJoiner`]) until
/// the run ends; writes the report. Ends when the plant stops, dies (noticed within about
/// 100 ms by its node), on SIGINT/SIGTERM, after `duration`, or when `watch` reports a failure.
fn attach(
    a: &AttachArgs,
    current_k: Option<Arc<AtomicU64>>,
    on_ready: Option<Box<dyn FnOnce() -> Result<()> + '_>>,
    mut watch: Option<Watch<'_>>,
) -> Result<Attached> {
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let dep = &a.dep;
    let node = deployment::node(dep, "monitor")?;
    let samples = deployment::pubsub::<Sample>(&node, dep, Role::Samples)?;
    let commands = deployment::pubsub::<Command>(&node, dep, Role::Commands)?;
    let telemetry = deployment::pubsub::<Telemetry>(&node, dep, Role::Telemetry)?;
    let truth = deployment::pubsub::<Truth>(&node, dep, Role::Truth)?;
    // A second of buffer per stream: the monitor may lag, never the loop (safe overflow).
    fn subscribe<T: std::fmt::Debug + iceoryx2::prelude::ZeroCopySend>(
        svc: &transport::deployment::PubSub<T>,
    ) -> Result<iceoryx2::port::subscriber::Subscriber<iceoryx2::prelude::ipc::Service, T, ()>>
    {
        svc.subscriber_builder()
            .buffer_size(1024)
            .create()
            .map_err(|e| anyhow!("subscriber: {e:?}"))
    }
    let (s_sub, c_sub) = (subscribe(&samples)?, subscribe(&commands)?);
    let (t_sub, g_sub) = (subscribe(&telemetry)?, subscribe(&truth)?);

    deployment::secure(dep)?;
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
    let mut seen_plant = false;
    // Whether the peers' nodes were ever seen in this domain (not in a tunnel's mirror).
    let (mut plant_node_seen, mut controller_node_seen) = (false, false);
    let (mut plant_checked, mut controller_checked) = (false, false);
    let mut last_truth_ns = start;
    let mut last_tel_ns = start;
    let mut seen_tel = false;
    let mut controller_said = false;
    let mut last_check_ns = start;
    let mut last_live = start;
    let mut last_plain = start;
    let mut first_t: Option<f64> = None;
    let mut failed: Option<String> = None;
    let mut sched: Vec<(String, String)> = Vec::new();
    let mut ending = false;
    let mut plant_ended = false;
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
                sched.push((format!("{who} scheduling"), proc_sched(pid)));
            }
        }
        events.see(&c, t);
        sink.push(signals::row_of(&c, t), events);
    };
    while !done {
        std::thread::sleep(Duration::from_millis(5));
        while let Ok((k, lat)) = floor_rx.try_recv() {
            timing.metrics[FLOOR].record(k as f64 * 1e-3, lat);
        }
        // Samples and commands first: each precedes its cycle's truth and telemetry.
        while let Ok(Some(s)) = s_sub.receive() {
            timing.seq[0].see(s.k);
            joiner.push_sample(&s);
            record!(sample, &s);
        }
        while let Ok(Some(c)) = c_sub.receive() {
            timing.seq[1].see(c.k);
            joiner.push_command(&c);
            record!(command, &c);
        }
        let now = rt::now_ns();
        while let Ok(Some(t)) = t_sub.receive() {
            timing.seq[2].see(t.k);
            joiner.push_telemetry(&t);
            record!(telemetry, &t);
            (seen_tel, last_tel_ns, controller_said) = (true, now, false);
        }
        while let Ok(Some(g)) = g_sub.receive() {
            timing.seq[3].see(g.k);
            joiner.push_truth(&g);
            record!(truth, &g);
            (seen_plant, last_truth_ns) = (true, now);
            plant_ended |= g.flags & protocol::flags::END_OF_RUN != 0;
            if let Some(ck) = &current_k {
                ck.store(g.k, Ordering::Relaxed);
            }
        }
        // Once, at each peer's first message: is its node visible in this domain (not through
        // a tunnel's mirror)? That decides how its silence is judged below.
        if seen_plant && !plant_checked {
            plant_checked = true;
            plant_node_seen = deployment::peer_state(dep, "plant")? == PeerState::Alive;
        }
        if seen_tel && !controller_checked {
            controller_checked = true;
            controller_node_seen = deployment::peer_state(dep, "controller")? == PeerState::Alive;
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
        if !ending && now - last_check_ns >= SILENCE_NS {
            if seen_plant && now - last_truth_ns >= SILENCE_NS {
                last_check_ns = now;
                // Gone with its END_OF_RUN cycle seen: it ended its run. Gone without: it died
                // (its dead node may already have been cleaned up by another process).
                match (deployment::peer_state(dep, "plant")?, plant_ended) {
                    (PeerState::Alive, _) => plant_node_seen = true,
                    (_, true) => ending = true,
                    // A domain in which the plant's node was never seen (a tunnel's mirror of a
                    // loop on another host): only the streams tell, after a longer silence.
                    (_, false) if !plant_node_seen && now - last_truth_ns < REMOTE_SILENCE_NS => {}
                    (st, false) => {
                        let how = if st == PeerState::Dead {
                            "its node is dead (killed or crashed)"
                        } else {
                            "its streams stopped without the end of its run"
                        };
                        events.death("plant", how);
                        failed = Some(format!(
                            "the plant died (last cycle k = {}): {how}",
                            timing.last_k
                        ));
                        ending = true;
                    }
                }
            } else if seen_tel && !controller_said && now - last_tel_ns >= SILENCE_NS {
                last_check_ns = now;
                let st = deployment::peer_state(dep, "controller")?;
                if st == PeerState::Alive {
                    controller_node_seen = true;
                } else if controller_node_seen || now - last_tel_ns >= REMOTE_SILENCE_NS {
                    controller_said = true;
                    let how = if st == PeerState::Dead {
                        "its node is dead (killed or crashed)"
                    } else {
                        "it exited"
                    };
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
        if !seen_plant && !ending && now - start > (a.wait_plant_s * 1e9) as u64 {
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
        timing.metrics[FLOOR].record(k as f64 * 1e-3, lat);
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
    let st = joiner.stats;
    setup.push((
        "join".into(),
        format!(
            "{} cycles without telemetry, {} without command, {} late messages, {} duplicates, {} plant restarts",
            st.without_telemetry, st.without_command, st.late, st.duplicates, st.restarts
        ),
    ));
    let changes: Vec<(u64, f64, String)> = events
        .changes
        .iter()
        .map(|c| {
            (
                c.k,
                c.t,
                format!("parameter epoch {} → {}", c.from_epoch, c.to_epoch),
            )
        })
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
        let marks: Vec<f64> = ks.iter().map(|k| *k as f64 * 1e-3).collect();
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
        t.cycles as f64 * 1e-3,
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

/// `monitor run`: validate, clean stale resources, refuse a live deployment, start plant and
/// controller in their own process groups, attach, apply the timeline, stop, clean up.
fn launch(path: &Path, out: Option<PathBuf>, no_plots: bool) -> Result<()> {
    let p = scenario::prepare(path)?;
    let dep = p
        .file
        .deployment
        .clone()
        .unwrap_or_else(|| deployment::DEFAULT_DEPLOYMENT.into());
    let census = deployment::scan_nodes(&dep, true)?;
    let members = census.loop_members();
    if !members.is_empty() {
        bail!("deployment {dep:?} is in use by a live run (nodes: {}); stop it first or set `deployment = \"...\"` in the scenario", members.join(", "));
    }
    if census.cleaned > 0 {
        eprintln!(
            "monitor: removed stale resources of {} dead node(s) of deployment {dep:?}",
            census.cleaned
        );
    }
    let out = out.unwrap_or_else(|| PathBuf::from("runs").join(format!("{}-{}", p.name, stamp())));
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let bin = std::env::current_exe()?
        .parent()
        .map(Path::to_path_buf)
        .ok_or_else(|| anyhow!("no binary folder"))?;
    let spawn = |exe: &str, args: &[&str]| -> Result<std::process::Child> {
        let log = std::fs::File::create(out.join(format!("{exe}.log")))?;
        std::process::Command::new(bin.join(exe))
            .args(args)
            // the children join the same domain (`--iox2-config`)
            .args(deployment::domain_file().into_iter().flat_map(|f| {
                [
                    std::ffi::OsString::from("--iox2-config"),
                    f.into_os_string(),
                ]
            }))
            .stdin(std::process::Stdio::null())
            .stdout(log.try_clone()?)
            .stderr(log)
            // Own process group: a monitor that dies (or a Ctrl-C to it) does not take the loop down.
            .process_group(0)
            .spawn()
            .with_context(|| {
                format!(
                    "starting {} (build all three binaries with `cargo build --release`)",
                    bin.join(exe).display()
                )
            })
    };
    let cfg = path.to_string_lossy().to_string();
    let children: std::cell::RefCell<Vec<(&str, std::process::Child)>> =
        std::cell::RefCell::new(Vec::new());
    rt::install_stop_handler();

    // The timeline goes through the plant's own parameter service, like `plant set`.
    let current_k = Arc::new(AtomicU64::new(0));
    let timeline = p.timeline.clone();
    let acks = Arc::new(std::sync::Mutex::new(Vec::<String>::new()));
    let over = Arc::new(AtomicBool::new(false));
    let tl_thread = {
        let (dep, ck, acks, over) = (dep.clone(), current_k.clone(), acks.clone(), over.clone());
        std::thread::spawn(move || {
            // Connect once the plant's parameter service exists, ahead of the first entry.
            let mut client = None;
            for (k_target, e) in timeline {
                while client.is_none() && !rt::stop_requested() && !over.load(Ordering::Relaxed) {
                    client = transport::client::ParamClient::connect(&dep).ok();
                    if client.is_none() {
                        std::thread::sleep(Duration::from_millis(20));
                    }
                }
                let Some(cl) = client.as_ref() else { return };
                while !monitor::timeline::due(ck.load(Ordering::Relaxed), k_target) {
                    if rt::stop_requested() || over.load(Ordering::Relaxed) {
                        return;
                    }
                    std::thread::sleep(Duration::from_micros(500));
                }
                let pairs: Vec<(&str, f64)> = e.set.iter().map(|(n, v)| (n.as_str(), *v)).collect();
                use monitor::timeline::{describe, Sent};
                let msg = match transport::client::build(ParamOp::Set, &pairs)
                    .and_then(|r| cl.request_exact(&r, Duration::from_secs(3)))
                {
                    Ok(transport::client::Outcome::Answered(r)) => {
                        describe(&e, Sent::Answered(&r), "")
                    }
                    Ok(transport::client::Outcome::Unreachable) => {
                        describe(&e, Sent::Unreachable, "")
                    }
                    Err(x) => describe(&e, Sent::NotDelivered, &x.to_string()),
                };
                // On a terminal the live view owns the screen; the report lists every change.
                if !std::io::stdout().is_terminal() {
                    eprintln!("monitor: timeline {msg}");
                }
                acks.lock().map(|mut a| a.push(msg)).ok();
            }
        })
    };

    let a = AttachArgs {
        print: true,
        dep: dep.clone(),
        out: out.clone(),
        duration: None,
        floor: RtConfig {
            fifo_priority: p.file.rt().plant.fifo_priority,
            timer_slack_ns: Some(1),
            ..Default::default()
        },
        no_plots,
        scenario: p.name.clone(),
        judge_after_s: p.file.judge_after_s,
        budget_us: p.budget_ns as f64 / 1e3,
        wait_plant_s: 30.0,
        extra_setup: vec![("scenario file".into(), cfg.clone())],
        record: true,
        scenario_file: Some(path.to_path_buf()),
    };
    let start_loop = || -> Result<()> {
        let plant = spawn(
            "plant",
            &[
                "run",
                "--config",
                &cfg,
                "--deployment",
                &dep,
                "--wait-controller",
                "10",
            ],
        )?;
        children.borrow_mut().push(("plant", plant));
        std::thread::sleep(Duration::from_millis(200));
        let ctrl = spawn(
            "controller",
            &["run", "--config", &cfg, "--deployment", &dep],
        )?;
        children.borrow_mut().push(("controller", ctrl));
        Ok(())
    };
    // A child that exits with a failure (killed, crashed, an error) ends the run: the report
    // names it, the others are stopped, and `monitor run` fails.
    let watch: Watch<'_> = Box::new(|| {
        for (name, child) in children.borrow_mut().iter_mut() {
            if let Ok(Some(st)) = child.try_wait() {
                if !st.success() {
                    return Some((name.to_string(), format!("exited with {st}")));
                }
            }
        }
        None
    });
    let res = attach(&a, Some(current_k), Some(Box::new(start_loop)), Some(watch));
    over.store(true, Ordering::Relaxed);
    let _ = tl_thread.join();
    let failing = res.as_ref().map(|x| x.failed.is_some()).unwrap_or(true);
    // A stop signal to the launcher stops the loop at once too (SPEC §2.6: within a period),
    // as does a failure; otherwise the children end by themselves at the scenario's end.
    let stop_now = failing || rt::stop_requested();
    // The plant ends at the scenario's duration and the controller when the plant is gone; give
    // them a moment, then make sure. After a failure the others are stopped at once.
    let mut child_failure: Option<String> = None;
    for (name, child) in children.borrow_mut().iter_mut() {
        let grace = if stop_now {
            Duration::from_millis(0)
        } else {
            Duration::from_secs(5)
        };
        let until = std::time::Instant::now() + grace;
        let mut termed = false;
        loop {
            match child.try_wait()? {
                Some(st) => {
                    if !st.success() && !termed {
                        eprintln!(
                            "monitor: {name} exited with {st}; see {}",
                            out.join(format!("{name}.log")).display()
                        );
                        child_failure.get_or_insert(format!("{name} exited with {st}"));
                    }
                    break;
                }
                None if !termed && std::time::Instant::now() >= until => {
                    // SAFETY: signalling our own child's pid.
                    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
                    termed = true;
                }
                None if termed
                    && std::time::Instant::now() >= until + Duration::from_millis(1000) =>
                {
                    let _ = child.kill();
                    let _ = child.wait();
                    break;
                }
                None => std::thread::sleep(Duration::from_millis(10)),
            }
        }
    }
    let acks = acks.lock().map(|a| a.clone()).unwrap_or_default();
    if !acks.is_empty() {
        let mut txt = std::fs::read_to_string(out.join("report.txt")).unwrap_or_default();
        txt.push_str("\ntimeline as sent by the launcher\n");
        for a in &acks {
            txt.push_str(&format!("  {a}\n"));
        }
        std::fs::write(out.join("report.txt"), txt)?;
    }
    // Processes release their nodes as they exit; retry briefly before reporting leftovers.
    let mut left = Vec::new();
    for _ in 0..20 {
        if let Err(e) = deployment::remove_if_idle(&dep) {
            eprintln!("monitor: cleaning deployment {dep:?}: {e}");
        }
        left = deployment::leftover_files(&dep);
        if left.is_empty() {
            break;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    if !left.is_empty() {
        // A tool that stays (a zenoh tunnel, an observer) keeps its own files: not a leak.
        let alive = deployment::scan_nodes(&dep, false)
            .map(|c| c.alive)
            .unwrap_or_default();
        if alive.is_empty() {
            eprintln!("monitor: iceoryx2 files of deployment {dep:?} still present: {left:?}");
        } else {
            eprintln!(
                "monitor: deployment {dep:?} still has live nodes of other tools ({}); their files stay with them",
                alive.join(", ")
            );
        }
    }
    let attached = res?;
    if let Some(f) = child_failure.or(attached.failed) {
        bail!("{f}; report in {}", out.display());
    }
    Ok(())
}

/// `monitor replay`: exit 0 identical, 1 different or incomplete (or an error).
fn replay_cmd(dir: &Path, scenario: Option<&Path>) -> Result<()> {
    let file = if dir.is_dir() {
        dir.join("recording.mcap")
    } else {
        dir.to_path_buf()
    };
    let rec = monitor::recording::Recording::open(&file)?;
    let text = match scenario {
        Some(p) => Some((
            p,
            std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?,
        )),
        None => None,
    };
    let r = monitor::replay::replay(&rec, text.as_ref().map(|(p, t)| (*p, t.as_str())))
        .map_err(|e| anyhow!("{}: {e}", file.display()))?;
    print!("{}", r.text());
    if !r.ok() {
        std::process::exit(1);
    }
    Ok(())
}

fn results(seeds: u64, out: &Path, figs: &Path, dir: &Path, duration: Option<f64>) -> Result<()> {
    let (runs, wall) = monitor::results::write_study(seeds, out, figs, dir, duration)?;
    println!("wrote {} ({runs} runs, {wall:.0} s)", out.display());
    Ok(())
}

fn bench_cmd(cycles: u64, scenario: &Path, out: Option<&Path>, json: Option<&Path>) -> Result<()> {
    if !(100..=1_000_000).contains(&cycles) {
        bail!("--cycles must be 100..=1000000");
    }
    let plant_fifo = scenario::prepare(scenario)?.file.rt().plant.fifo_priority;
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
        };
        attach(&a, None, None, None).map(|x| x.timing)
    };
    let t0 = std::time::Instant::now();
    let (md, figures) = bench::run(cycles, scenario, &attach_fn)?;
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
