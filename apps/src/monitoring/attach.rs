//! `monitor attach`, and the attach inside `monitor run` and `monitor bench`: joins a running
//! loop's four streams into cycles in k order, shows them live, judges its peers' liveness
//! ([`monitor::live::liveness`]), records, and writes the report. The decisions are the monitor
//! library's (join, liveness, events, signals, report); this is their wiring to the ports.

use super::beside::FloorThread;
use super::dashboard;
use super::offline::setup_block;
use anyhow::{Context, Result};
use monitor::events::EventLog;
use monitor::live::join::{Cycle, CycleJoiner};
use monitor::live::live_view::LiveView;
use monitor::live::liveness::{Liveness, NodeState, Peer, Verdict};
use monitor::observer::{Finish, Observer};
use monitor::recording::tap::{Pace, Tap, Viewer};
use monitor::recording::Recorder;
use monitor::report;
use monitor::schema::Wire;
use monitor::signals::{self, SignalRow, LIVE_CSV_BATCH};
use monitor::timing::Timing;
use protocol::PERIOD_S;
use rt::{self, RtConfig};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;
use transport::deployment;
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
    /// Also serve the streams live over the Foxglove WebSocket protocol on HOST:PORT (Foxglove,
    /// Lichtblick, PlotJuggler); the usual port is 127.0.0.1:8765. Default: off.
    #[arg(long, value_name = "HOST:PORT")]
    pub foxglove: Option<String>,
}

/// Exit status of `monitor attach` when a peer died or no plant came (the report is written).
pub const EXIT_PEER_FAILED: i32 = 2;

/// `monitor attach`: attach until the plant ends (or dies, or SIGINT), report, clean up.
/// Returns the exit status: 0, or [`EXIT_PEER_FAILED`].
pub fn attach_cmd(c: AttachCli) -> Result<i32> {
    let AttachCli {
        deployment,
        out,
        duration,
        floor_priority,
        wait_plant,
        no_plots,
        scenario,
        foxglove,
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
            foxglove,
        },
        Launcher::default(),
    );
    // The last one out removes the deployment's files (a no-op while a node lives).
    let _ = deployment::remove_if_idle(&dep);
    match r? {
        Attached {
            failed: Some(f), ..
        } => {
            eprintln!("monitor: {f}");
            Ok(EXIT_PEER_FAILED)
        }
        _ => Ok(0),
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
    /// Serve the live view on this HOST:PORT.
    pub foxglove: Option<String>,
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

/// Ends the launcher's timeline and hands over (heading, one line per entry).
pub type TimelineEnd<'a> = Box<dyn FnOnce() -> (String, Vec<String>) + 'a>;

/// What `monitor run` adds to an attach; `Launcher::default()` for `monitor attach`.
#[derive(Default)]
pub struct Launcher<'a> {
    /// Where the attach publishes the plant's latest k (the launcher's timeline waits on it).
    pub current_k: Option<Arc<AtomicU64>>,
    /// Starts the loop once the subscribers exist, so not one cycle goes unseen.
    pub on_ready: Option<Box<dyn FnOnce() -> Result<()> + 'a>>,
    /// Checked every round: a child that failed ends the run.
    pub watch: Option<Watch<'a>>,
    /// Ends the launcher's timeline and hands over what became of each entry (heading, lines),
    /// for the report's timeline section; called once the run's cycles are all in.
    pub timeline: Option<TimelineEnd<'a>>,
}

/// An attach: the join of the four streams into cycles, and the observer they go to (timing
/// histograms, event log, rows, signals.csv, recording), in constant memory.
struct Observed<'a> {
    dep: &'a str,
    joiner: CycleJoiner,
    o: Observer,
    first_t: Option<f64>,
    /// Scheduling of the peers as the kernel applied it, read at the first cycle.
    sched: Vec<(String, String)>,
}

impl Observed<'_> {
    /// Logs a liveness verdict. None: the run goes on; Some(failure): it ends, failing when the
    /// failure is Some (the plant died), fine when the plant ended. A gone controller is said
    /// once (printed when `print`) and the run goes on.
    fn take_verdict(&mut self, v: Verdict, print: bool) -> Option<Option<String>> {
        match v {
            Verdict::Quiet => None,
            Verdict::PlantEnded => Some(None),
            Verdict::PlantDied(how) => {
                self.o.events.death("plant", how);
                let k = self.o.timing.last_k;
                Some(Some(format!("the plant died (last cycle k = {k}): {how}")))
            }
            Verdict::ControllerGone(how) => {
                self.o.events.death("controller", how);
                if print {
                    let k = self.o.timing.last_k;
                    eprintln!("monitor: the controller is gone ({how}) after k = {k}");
                }
                None
            }
        }
    }

    /// Takes everything queued on the four streams into the joiner and the observer (samples
    /// and commands first: each precedes its cycle's truth and telemetry) and tells `live` who
    /// spoke.
    fn drain(
        &mut self,
        ports: &MonitorPorts,
        live: &mut Liveness,
        now: u64,
        current_k: Option<&AtomicU64>,
    ) {
        while let Ok(Some(s)) = ports.samples.receive() {
            self.joiner.push_sample(&s);
            self.o.message(Wire::Sample(*s));
        }
        while let Ok(Some(c)) = ports.commands.receive() {
            self.joiner.push_command(&c);
            self.o.message(Wire::Command(*c));
        }
        while let Ok(Some(t)) = ports.telemetry.receive() {
            self.joiner.push_telemetry(&t);
            self.o.message(Wire::Telemetry(*t));
            live.telemetry(now);
        }
        while let Ok(Some(x)) = ports.settings_changes.receive() {
            let change = monitor::schema::pb::SettingsChange::of(&x);
            self.o.message(Wire::SettingsChange(change));
        }
        while let Ok(Some(g)) = ports.truth.receive() {
            self.joiner.push_truth(&g);
            self.o.message(Wire::Truth(*g));
            live.truth(now, g.flags & protocol::flags::END_OF_RUN != 0);
            if let Some(ck) = current_k {
                ck.store(g.k, Ordering::Relaxed);
            }
        }
    }

    /// One joined cycle, in k order: into the histograms, then the observer.
    fn take(&mut self, c: Cycle) {
        let g = &c.truth;
        let timing = &mut self.o.timing;
        timing.add_cycle(g, c.telemetry.as_ref(), c.command.map(|x| x.send_ns));
        let t = timing.t_of(g.t_k_ns, g.k);
        if self.first_t.is_none() {
            self.first_t = Some(t);
            // Scheduling as applied, read from the kernel while the processes run.
            for (who, pid) in deployment_pids(self.dep) {
                self.sched
                    .push((format!("{who} scheduling"), rt::proc_sched(pid)));
            }
        }
        self.o.joined(&c, &signals::row_of(&c, t));
    }

    /// Takes every cycle the joiner has completed; true once `duration` s of cycles are in.
    fn take_ready(&mut self, duration: Option<f64>) -> bool {
        let mut enough = false;
        while let Some(c) = self.joiner.pop() {
            self.take(c);
            if let (Some(d), Some(f)) = (duration, self.first_t) {
                enough |= self.o.timing.last_k as f64 * PERIOD_S - f >= d;
            }
        }
        enough
    }
}

/// Joins samples, commands, telemetry and truth into cycles in k order ([`CycleJoiner`]) until
/// the run ends; writes the report. Ends when the plant stops, dies (noticed within about
/// 100 ms by its node), on SIGINT/SIGTERM, after `duration`, or when `watch` reports a failure.
pub fn attach(a: &AttachArgs, launcher: Launcher<'_>) -> Result<Attached> {
    let Launcher {
        current_k,
        on_ready,
        mut watch,
        timeline,
    } = launcher;
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let dep = &a.dep;
    let ports = MonitorPorts::open(dep)?;
    // Before the loop starts: a port that cannot be served is an error, not a silent run.
    let live = open_live_view(a)?;
    // Subscribers exist: now the loop may start (launcher), so not one cycle goes unseen.
    if let Some(f) = on_ready {
        f()?;
    }
    let floor = FloorThread::start(a.floor.clone())?;
    let start_wall = std::time::SystemTime::now();
    let start = rt::now_ns();
    let rec_path = a.out.join("recording.mcap");
    let wall_ns = start_wall
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as i128)
        .unwrap_or(0);
    let offset_ns = wall_ns - start as i128;
    let rec = open_recording(a, &rec_path, offset_ns)?;
    let viewer = live.map(|l| Box::new(l) as Box<dyn Viewer>);
    let tap = (rec.is_some() || viewer.is_some())
        .then(|| Tap::start(rec, viewer, offset_ns, Pace::NeverWait))
        .transpose()
        .context("starting the recorder thread")?;
    let mut obs = Observed {
        dep,
        joiner: CycleJoiner::default(),
        o: Observer::new(&a.out, a.judge_after_s, LIVE_CSV_BATCH, tap)?,
        first_t: None,
        sched: Vec::new(),
    };
    let mut screen = Screen::new(a, start);
    let node_state =
        |peer: Peer| -> Result<NodeState> { Ok(deployment::peer_state(dep, peer.node_name())?) };
    let mut live = Liveness::new(start);
    let mut failed: Option<String> = None;
    let mut ending = false;
    // After the end, 10 more rounds (50 ms) drain the last commands and telemetry.
    let mut grace = 0u32;
    while grace <= 10 {
        std::thread::sleep(Duration::from_millis(5));
        floor.collect(&mut obs.o.timing);
        let now = rt::now_ns();
        obs.drain(&ports, &mut live, now, current_k.as_deref());
        // Once, at each peer's first message: is its node visible in this domain (not through
        // a tunnel's mirror)? That decides how its silence is judged.
        while let Some(peer) = live.first_look_due() {
            live.first_look(peer, node_state(peer)?);
        }
        ending |= obs.take_ready(a.duration);
        // Liveness, asked only after 100 ms of silence (it lists the deployment's nodes).
        if let Some(peer) = (!ending).then(|| live.check_due(now)).flatten() {
            let verdict = live.judge(now, peer, node_state(peer)?);
            let print = a.print && screen.dash.is_none();
            if let Some(end) = obs.take_verdict(verdict, print) {
                failed = end.or(failed);
                ending = true;
            }
        }
        if !ending {
            if let Some((who, how)) = watch.as_mut().and_then(|w| w()) {
                obs.o.events.death(&who, &how);
                failed = Some(format!("{who} {how}"));
                ending = true;
            }
        }
        if !ending && live.no_plant_within(now, (a.wait_plant_s * 1e9) as u64) {
            failed = Some(no_plant(dep, a.wait_plant_s));
            ending = true;
        }
        ending |= rt::stop_requested();
        if ending {
            grace += 1;
        }
        screen.update(a, &obs, now);
    }
    for c in obs.joiner.flush() {
        obs.take(c);
    }
    let floor_line = floor.finish(&mut obs.o.timing)?;
    drop(screen);
    let timeline = timeline
        .map(|end| end())
        .filter(|(_, lines)| !lines.is_empty());
    report_attached(a, obs, failed, floor_line, start_wall, timeline)
}

/// The Foxglove live view, when `--foxglove` asks for one: a port that cannot be served is an
/// error before the loop starts, not a silent run.
fn open_live_view(a: &AttachArgs) -> Result<Option<LiveView>> {
    let Some(addr) = &a.foxglove else {
        return Ok(None);
    };
    let l = LiveView::start(addr)?;
    if a.print {
        eprintln!(
            "monitor: live view on ws://{} (Foxglove WebSocket protocol)",
            l.addr
        );
    }
    Ok(Some(l))
}

/// The recording, when the attach records: `recording.mcap` with the scenario file's text as
/// an attachment where there is one.
fn open_recording(
    a: &AttachArgs,
    path: &std::path::Path,
    offset_ns: i128,
) -> Result<Option<Recorder>> {
    if !a.record {
        return Ok(None);
    }
    let text = match &a.scenario_file {
        Some(p) => Some((
            p.display().to_string(),
            std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?,
        )),
        None => None,
    };
    let sc = text.as_ref().map(|(p, t)| (p.as_str(), t.as_str()));
    Ok(Some(Recorder::create(path, offset_ns, sc)?))
}

/// Why the run fails when no plant appeared within `wait_s`. In another domain (a loop on
/// another host, through a tunnel) the likely cause is a tunnel that never connected: it says
/// where the monitor looked.
fn no_plant(dep: &str, wait_s: f64) -> String {
    let hint = match deployment::domain_file() {
        Some(f) => format!(
            " (in the iceoryx2 domain of {}: a loop on another host appears there only \
             once a tunnel between the hosts is connected and has mirrored its services; \
             check that the tunnel runs at both ends)",
            f.display()
        ),
        None => String::new(),
    };
    format!("no plant in deployment {dep:?} within {wait_s} s{hint}")
}

/// What the terminal shows while attached: the dashboard on a terminal (sized for the arm's
/// joints, so it starts with the first joined row; a terminal that cannot be set up gets the
/// plain lines), otherwise a plain line every 500 ms when printing.
struct Screen {
    want_dash: bool,
    dash: Option<dashboard::Dashboard>,
    start: u64,
    last_live: u64,
    last_plain: u64,
}

impl Screen {
    fn new(a: &AttachArgs, start: u64) -> Self {
        let tty = std::io::stdout().is_terminal() && std::env::var_os("RAMP_PLAIN").is_none();
        Self {
            want_dash: tty && a.print,
            dash: None,
            start,
            last_live: start,
            last_plain: start,
        }
    }

    /// Redraws at most every 250 ms.
    fn update(&mut self, a: &AttachArgs, obs: &Observed<'_>, now: u64) {
        if now - self.last_live <= 250_000_000 {
            return;
        }
        self.last_live = now;
        if self.want_dash && self.dash.is_none() {
            if let Some(r) = obs.o.rows.last.as_ref() {
                self.dash = dashboard::Dashboard::new(
                    &format!("ramp monitor: {} (deployment {})", a.scenario, a.dep),
                    r.joints,
                );
                self.want_dash = self.dash.is_some();
            }
        }
        match self.dash.as_mut() {
            Some(d) => d.draw(
                &obs.o.timing,
                obs.o.rows.last.as_ref(),
                (now - self.start) as f64 * 1e-9,
            ),
            None if a.print && !self.want_dash && now - self.last_plain > 500_000_000 => {
                self.last_plain = now;
                live_line(&obs.o.timing, obs.o.rows.last.as_ref());
            }
            None => {}
        }
    }
}

/// The report of an attach: its setup block, then the observer's report.
fn report_attached(
    a: &AttachArgs,
    obs: Observed<'_>,
    failed: Option<String>,
    floor_line: String,
    start_wall: std::time::SystemTime,
    timeline: Option<(String, Vec<String>)>,
) -> Result<Attached> {
    let Observed {
        o,
        mut sched,
        joiner,
        ..
    } = obs;
    let mut setup = setup_block(&a.extra_setup);
    if let Some(f) = deployment::domain_file() {
        setup.push(("iceoryx2 domain".into(), f.display().to_string()));
    }
    setup.append(&mut sched);
    setup.push(("monitor timer floor".into(), floor_line));
    setup.push(("deployment".into(), a.dep.clone()));
    setup.push(("join".into(), joiner.stats.describe()));
    let done = o.finish(Finish {
        scenario: &a.scenario,
        setup,
        timed: Some((a.budget_us, start_wall)),
        failure: failed.clone(),
        timeline,
        plots: !a.no_plots,
        live_view: a.foxglove.clone(),
    })?;
    if a.print {
        print!("{}", report::report_txt(&done.summary));
        println!("report in {}", a.out.display());
    }
    Ok(Attached {
        timing: done.timing,
        events: done.summary.events.unwrap_or_default(),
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
