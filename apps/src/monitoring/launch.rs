//! `monitor run`: validate, clean stale resources, refuse a live deployment, start plant and
//! controller in their own process groups, attach, apply the timeline, stop, clean up.

use super::attach::{attach, AttachArgs, Watch};
use super::offline::stamp;
use anyhow::{anyhow, bail, Context, Result};
use monitor::scenario;
use protocol::ParamOp;
use rt::{self, RtConfig};
use std::io::IsTerminal;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;
use transport::client::Outcome;
use transport::deployment;

/// `monitor run`: validate, clean stale resources, refuse a live deployment, start plant and
/// controller in their own process groups, attach, apply the timeline, stop, clean up.
/// How long a deployment must be untouched (and without a live node) for `monitor run` to
/// remove it when it starts ([`deployment::prune`]).
pub const PRUNE_IDLE: std::time::Duration = std::time::Duration::from_secs(3600);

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
    // Deployments of this user idle for an hour (every test run, every script leaves one).
    match deployment::prune(PRUNE_IDLE) {
        Ok(p) if !p.removed.is_empty() => eprintln!(
            "monitor: removed {} deployment(s) idle for over an hour under {}",
            p.removed.len(),
            deployment::home_path().display()
        ),
        Ok(_) => {}
        Err(e) => eprintln!("monitor: not pruning idle deployments: {e}"),
    }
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
    let outlive = p.file.launch.children_outlive_monitor;
    let launcher = std::process::id() as libc::pid_t;
    let spawn = |exe: &str, args: &[&str]| -> Result<std::process::Child> {
        let log = std::fs::File::create(out.join(format!("{exe}.log")))?;
        let mut cmd = std::process::Command::new(bin.join(exe));
        if !outlive {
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
                    bin.join(exe).display()
                )
            })
    };
    let cfg = path.to_string_lossy().to_string();
    let children: std::cell::RefCell<Vec<(&str, std::process::Child)>> =
        std::cell::RefCell::new(Vec::new());
    rt::install_stop_handler();

    // The timeline goes through the plant's own parameter service, like `plant set`, and the
    // controller's settings service, like `controller set`.
    let current_k = Arc::new(AtomicU64::new(0));
    let timeline = p.timeline.clone();
    let acks = Arc::new(std::sync::Mutex::new(Vec::<String>::new()));
    let over = Arc::new(AtomicBool::new(false));
    let tl_thread = {
        let (dep, ck, acks, over) = (dep.clone(), current_k.clone(), acks.clone(), over.clone());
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
                while !monitor::timeline::due(ck.load(Ordering::Relaxed), k_target) {
                    if give_up() {
                        return;
                    }
                    std::thread::sleep(Duration::from_micros(500));
                }
                use monitor::timeline::{describe, Sent};
                let mut msgs = Vec::new();
                if let (false, Some(cl)) = (e.set.is_empty(), plant.as_ref()) {
                    let pairs: Vec<(&str, f64)> =
                        e.set.iter().map(|(n, v)| (n.as_str(), *v)).collect();
                    msgs.push(
                        match transport::client::build(ParamOp::Set, &pairs)
                            .and_then(|r| cl.request_exact(&r, Duration::from_secs(3)))
                        {
                            Ok(Outcome::Answered(r) | Outcome::Asked(r)) => {
                                describe(&e, Sent::Answered(&r), "")
                            }
                            Ok(Outcome::Unreachable) => {
                                describe::<protocol::ParamResponse>(&e, Sent::Unreachable, "")
                            }
                            Err(x) => describe::<protocol::ParamResponse>(
                                &e,
                                Sent::NotDelivered,
                                &x.to_string(),
                            ),
                        },
                    );
                }
                if let (Some(c), Some(cl)) = (e.controller.as_ref(), ctrl.as_ref()) {
                    let text = toml::to_string(c).unwrap_or_default();
                    msgs.push(
                        match transport::client::settings_request(ParamOp::Set, &text)
                            .and_then(|r| cl.request_exact(&r, Duration::from_secs(3)))
                        {
                            Ok(Outcome::Answered(r) | Outcome::Asked(r)) => {
                                describe(&e, Sent::Answered(&r), "")
                            }
                            Ok(Outcome::Unreachable) => {
                                describe::<protocol::SettingsResponse>(&e, Sent::Unreachable, "")
                            }
                            Err(x) => describe::<protocol::SettingsResponse>(
                                &e,
                                Sent::NotDelivered,
                                &x.to_string(),
                            ),
                        },
                    );
                }
                for msg in msgs {
                    // On a terminal the live view owns the screen; the report lists every change.
                    if !std::io::stdout().is_terminal() {
                        eprintln!("monitor: timeline {msg}");
                    }
                    acks.lock().map(|mut a| a.push(msg)).ok();
                }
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
        foxglove,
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
        // The controller starts once the plant's ports exist (its pid file is written right
        // after), so neither creates the other's services; a plant that fails first is the
        // watch's to report, and the controller's own connect timeout covers a slow one.
        let pid_file = deployment::pid_file(&dep, "plant");
        let until = std::time::Instant::now() + Duration::from_secs(10);
        while !pid_file.exists() && std::time::Instant::now() < until && !rt::stop_requested() {
            let exited = children.borrow_mut()[0]
                .1
                .try_wait()
                .ok()
                .flatten()
                .is_some();
            if exited {
                break;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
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
    // A stop signal to the launcher stops the loop at once too (docs/design.md §2: within a period),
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
