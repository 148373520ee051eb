//! `monitor run`: validate, clean stale resources, refuse a live deployment, start plant and
//! controller in their own process groups, attach, apply the timeline, stop, clean up.

use super::attach::{attach, AttachArgs, Launcher, Watch};
use super::offline::stamp;
use anyhow::{anyhow, bail, Context, Result};
use monitor::scenario::{self, Prepared};
use protocol::ParamOp;
use rt::{self, RtConfig};
use std::cell::RefCell;
use std::io::IsTerminal;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::Child;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use transport::client::Outcome;
use transport::deployment;

/// How long a deployment must be untouched (and without a live node) for `monitor run` to
/// remove it when it starts ([`deployment::prune`]).
pub const PRUNE_IDLE: std::time::Duration = std::time::Duration::from_secs(3600);

/// The children `monitor run` started, by binary name, in start order (plant first).
type Children = RefCell<Vec<(&'static str, Child)>>;

/// `monitor run`: validate, clean stale resources, refuse a live deployment, start plant and
/// controller in their own process groups, attach, apply the timeline, stop, clean up.
pub fn launch(
    path: &Path,
    out: Option<PathBuf>,
    no_plots: bool,
    foxglove: Option<String>,
) -> Result<()> {
    let p = scenario::prepare(path)?;
    let dep = p
        .file
        .deployment
        .clone()
        .unwrap_or_else(|| deployment::DEFAULT_DEPLOYMENT.into());
    claim_deployment(&dep)?;
    let out = out.unwrap_or_else(|| PathBuf::from("runs").join(format!("{}-{}", p.name, stamp())));
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let spawner = Spawner::new(&out, p.file.launch.children_outlive_monitor)?;
    let cfg = path.to_string_lossy().to_string();
    let children: Children = RefCell::new(Vec::new());
    rt::install_stop_handler();

    let current_k = Arc::new(AtomicU64::new(0));
    let acks = Arc::new(Mutex::new(Vec::<String>::new()));
    let over = Arc::new(AtomicBool::new(false));
    let tl_thread = send_timeline(&p, &dep, current_k.clone(), acks.clone(), over.clone());

    let a = attach_args(&p, path, &dep, &out, &cfg, no_plots, foxglove);
    let start_loop = || start_plant_then_controller(&spawner, &children, &cfg, &dep);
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
    // The timeline's outcomes go into the report as the observer finishes it: the thread is
    // ended (an entry not yet due is not sent) and its lines handed over.
    let end_timeline = || {
        over.store(true, Ordering::Relaxed);
        let _ = tl_thread.join();
        let lines = acks.lock().map(|a| a.clone()).unwrap_or_default();
        ("timeline as sent by the launcher".to_string(), lines)
    };
    let res = attach(
        &a,
        Launcher {
            current_k: Some(current_k),
            on_ready: Some(Box::new(start_loop)),
            watch: Some(watch),
            timeline: Some(Box::new(end_timeline)),
        },
    );
    let failing = res.as_ref().map(|x| x.failed.is_some()).unwrap_or(true);
    // A stop signal to the launcher stops the loop at once too (docs/design.md §2: within a period),
    // as does a failure; otherwise the children end by themselves at the scenario's end.
    let stop_now = failing || rt::stop_requested();
    let child_failure = stop_children(&children, stop_now, &out)?;
    release_deployment(&dep);
    let attached = res?;
    if let Some(f) = child_failure.or(attached.failed) {
        bail!("{f}; report in {}", out.display());
    }
    Ok(())
}

/// Prunes this user's deployments idle for an hour (every test run, every script leaves one),
/// refuses `dep` if a live run holds it, and removes the resources of its dead nodes.
fn claim_deployment(dep: &str) -> Result<()> {
    match deployment::prune(PRUNE_IDLE) {
        Ok(p) if !p.removed.is_empty() => eprintln!(
            "monitor: removed {} deployment(s) idle for over an hour under {}",
            p.removed.len(),
            deployment::home_path().display()
        ),
        Ok(_) => {}
        Err(e) => eprintln!("monitor: not pruning idle deployments: {e}"),
    }
    deployment::mark_in_use(dep);
    let census = deployment::scan_nodes(dep, true)?;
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
    Ok(())
}

/// Starts the sibling binaries of this one, each logging to `<out>/<exe>.log`, in its own
/// process group, with the launcher's death signalled to it unless the children outlive it.
struct Spawner<'a> {
    bin: PathBuf,
    out: &'a Path,
    outlive: bool,
    launcher: libc::pid_t,
}

impl<'a> Spawner<'a> {
    fn new(out: &'a Path, outlive: bool) -> Result<Self> {
        let bin = std::env::current_exe()?
            .parent()
            .map(Path::to_path_buf)
            .ok_or_else(|| anyhow!("no binary folder"))?;
        Ok(Self {
            bin,
            out,
            outlive,
            launcher: std::process::id() as libc::pid_t,
        })
    }

    fn spawn(&self, exe: &str, args: &[&str]) -> Result<Child> {
        let log = std::fs::File::create(self.out.join(format!("{exe}.log")))?;
        let mut cmd = std::process::Command::new(self.bin.join(exe));
        if !self.outlive {
            let launcher = self.launcher;
            // SAFETY: between fork and exec only async-signal-safe calls: prctl and getppid.
            unsafe {
                cmd.pre_exec(move || {
                    // The kernel sends SIGTERM when this launcher dies, however it dies; the
                    // child then stops as it does on any SIGTERM, cleaning up.
                    if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                        return Err(std::io::Error::last_os_error());
                    }
                    // The launcher died before the prctl: nobody would send it.
                    if libc::getppid() != launcher {
                        return Err(std::io::Error::other("the launcher is gone"));
                    }
                    Ok(())
                });
            }
        }
        cmd.args(args)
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
            // Own process group: a Ctrl-C to the monitor's terminal does not reach the loop (the
            // monitor stops it in order); a monitor killed outright takes it down only through
            // the death signal above, unless `[launch] children_outlive_monitor = true`.
            .process_group(0)
            .spawn()
            .with_context(|| {
                format!(
                    "starting {} (build all three binaries with `cargo build --release`)",
                    self.bin.join(exe).display()
                )
            })
    }
}

/// Starts the plant, waits (up to 10 s) for its pid file, then starts the controller: the
/// controller starts once the plant's ports exist (the pid file is written right after), so
/// neither creates the other's services. A plant that fails first is the watch's to report,
/// and the controller's own connect timeout covers a slow one.
fn start_plant_then_controller(
    spawner: &Spawner<'_>,
    children: &Children,
    cfg: &str,
    dep: &str,
) -> Result<()> {
    let plant = spawner.spawn(
        "plant",
        &[
            "run",
            "--config",
            cfg,
            "--deployment",
            dep,
            "--wait-controller",
            "10",
        ],
    )?;
    children.borrow_mut().push(("plant", plant));
    wait_for_plant_ports(dep, || {
        rt::stop_requested()
            || children.borrow_mut()[0]
                .1
                .try_wait()
                .ok()
                .flatten()
                .is_some()
    });
    let ctrl = spawner.spawn("controller", &["run", "--config", cfg, "--deployment", dep])?;
    children.borrow_mut().push(("controller", ctrl));
    Ok(())
}

/// Waits until the plant of `dep` has its ports (its pid file is written right after them),
/// for at most 10 s, or until `give_up` says so (the plant exited, a stop was asked): the
/// controller is started after it, so neither creates the other's services.
pub(super) fn wait_for_plant_ports(dep: &str, mut give_up: impl FnMut() -> bool) {
    let pid_file = deployment::pid_file(dep, "plant");
    let until = Instant::now() + Duration::from_secs(10);
    while !pid_file.exists() && Instant::now() < until && !give_up() {
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// What `monitor run` attaches with: the scenario's name, budget and floor, a recording, the
/// launcher's wait for its own plant.
fn attach_args(
    p: &Prepared,
    path: &Path,
    dep: &str,
    out: &Path,
    cfg: &str,
    no_plots: bool,
    foxglove: Option<String>,
) -> AttachArgs {
    AttachArgs {
        print: true,
        dep: dep.to_string(),
        out: out.to_path_buf(),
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
        extra_setup: vec![("scenario file".into(), cfg.to_string())],
        record: true,
        scenario_file: Some(path.to_path_buf()),
        foxglove,
    }
}

/// The timeline's thread: each entry goes, when its k is due, through the plant's own parameter
/// service (like `plant set`) and the controller's settings service (like `controller set`);
/// each outcome is pushed to `acks` (and printed unless stdout is a terminal, which the live view
/// owns). It ends with the timeline, a stop request, or `over`.
fn send_timeline(
    p: &Prepared,
    dep: &str,
    current_k: Arc<AtomicU64>,
    acks: Arc<Mutex<Vec<String>>>,
    over: Arc<AtomicBool>,
) -> JoinHandle<()> {
    let timeline = p.timeline.clone();
    let dep = dep.to_string();
    std::thread::spawn(move || {
        // Connect once the services exist, ahead of the first entry that needs each.
        let mut plant = None;
        let mut ctrl = None;
        let give_up = || rt::stop_requested() || over.load(Ordering::Relaxed);
        for (k_target, e) in timeline {
            if !e.set.is_empty() {
                while plant.is_none() && !give_up() {
                    plant = transport::client::ParamClient::connect(&dep).ok();
                    if plant.is_none() {
                        std::thread::sleep(Duration::from_millis(20));
                    }
                }
            }
            if e.controller.is_some() {
                while ctrl.is_none() && !give_up() {
                    ctrl = transport::client::SettingsClient::connect(&dep).ok();
                    if ctrl.is_none() {
                        std::thread::sleep(Duration::from_millis(20));
                    }
                }
            }
            if give_up() {
                return;
            }
            while !monitor::timeline::due(current_k.load(Ordering::Relaxed), k_target) {
                if give_up() {
                    return;
                }
                std::thread::sleep(Duration::from_micros(500));
            }
            for msg in send_entry(&e, plant.as_ref(), ctrl.as_ref()) {
                if !std::io::stdout().is_terminal() {
                    eprintln!("monitor: timeline {msg}");
                }
                acks.lock().map(|mut a| a.push(msg)).ok();
            }
        }
    })
}

/// Sends one timeline entry: its parameter set to the plant, its settings change to the
/// controller (each within 3 s), and describes each outcome.
fn send_entry(
    e: &::scenario::TimelineEntry,
    plant: Option<&transport::client::ParamClient>,
    ctrl: Option<&transport::client::SettingsClient>,
) -> Vec<String> {
    let mut msgs = Vec::new();
    if let (false, Some(cl)) = (e.set.is_empty(), plant) {
        let pairs: Vec<(&str, f64)> = e.set.iter().map(|(n, v)| (n.as_str(), *v)).collect();
        let sent = transport::client::build(ParamOp::Set, &pairs)
            .and_then(|r| cl.request_exact(&r, Duration::from_secs(3)));
        msgs.push(described(e, sent));
    }
    if let (Some(c), Some(cl)) = (e.controller.as_ref(), ctrl) {
        let text = toml::to_string(c).unwrap_or_default();
        let sent = transport::client::settings_request(ParamOp::Set, &text)
            .and_then(|r| cl.request_exact(&r, Duration::from_secs(3)));
        msgs.push(described(e, sent));
    }
    msgs
}

/// The report's line for what became of a request of entry `e`.
fn described<A: monitor::timeline::Acked, E: std::fmt::Display>(
    e: &::scenario::TimelineEntry,
    sent: Result<Outcome<A>, E>,
) -> String {
    use monitor::timeline::{describe, Sent};
    match sent {
        Ok(Outcome::Answered(r) | Outcome::Asked(r)) => describe(e, Sent::Answered(&r), ""),
        Ok(Outcome::Unreachable) => describe::<A>(e, Sent::Unreachable, ""),
        Err(x) => describe::<A>(e, Sent::NotDelivered, &x.to_string()),
    }
}

/// Ends the children: the plant ends at the scenario's duration and the controller when the
/// plant is gone, so each gets 5 s (none after a failure or a stop request), then SIGTERM, then
/// after 1 s more SIGKILL. Returns the first child that exited with a failure of its own (not
/// after our SIGTERM), naming its log.
fn stop_children(children: &Children, stop_now: bool, out: &Path) -> Result<Option<String>> {
    let mut child_failure: Option<String> = None;
    for (name, child) in children.borrow_mut().iter_mut() {
        let grace = if stop_now {
            Duration::from_millis(0)
        } else {
            Duration::from_secs(5)
        };
        let until = Instant::now() + grace;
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
                None if !termed && Instant::now() >= until => {
                    // SAFETY: signalling our own child's pid.
                    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
                    termed = true;
                }
                None if termed && Instant::now() >= until + Duration::from_millis(1000) => {
                    let _ = child.kill();
                    let _ = child.wait();
                    break;
                }
                None => std::thread::sleep(Duration::from_millis(10)),
            }
        }
    }
    Ok(child_failure)
}

/// Removes the deployment's files once its processes released their nodes (retrying for 2 s),
/// and says what is left: a tool that stays (a zenoh tunnel, an observer) keeps its own files,
/// which is not a leak.
fn release_deployment(dep: &str) {
    let mut left = Vec::new();
    for _ in 0..20 {
        if let Err(e) = deployment::remove_if_idle(dep) {
            eprintln!("monitor: cleaning deployment {dep:?}: {e}");
        }
        left = deployment::leftover_files(dep);
        if left.is_empty() {
            break;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    if !left.is_empty() {
        let alive = deployment::scan_nodes(dep, false)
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
}
