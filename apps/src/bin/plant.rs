//! The plant process: owns the 1 kHz clock, publishes samples, applies commands, serves
//! parameter requests. The physics is `plant::PlantSim`; this file is wiring.

use anyhow::{anyhow, bail, Context, Result};
use apps::RtArgs;
use clap::{Parser, Subcommand};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use plant::config::PlantConfig;
use plant::params::{Decision, ParamDesk};
use plant::sim::{ParamSet, PlantSetup, PlantSim, TS, TS_NS};
use plant::{wire, Arm, ArmSpec, Planar2};
use protocol::{flags, read_str, Command, ParamOp, ParamRequest, ParamResponse, Sample, Truth};
use rt::{self, WaitMode};
use scenario::{ScenarioFile, Trajectory};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc;
use std::sync::Arc;
use std::time::Duration;
use transport::client::Outcome;
use transport::deployment::{self, Role};

#[derive(Parser)]
#[command(
    name = "plant",
    about = "The simulated robot: a real-time 1 kHz process, its parameters, and an offline model check"
)]
struct Cli {
    #[command(flatten)]
    domain: apps::DomainArgs,
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run the plant in real time at 1 kHz.
    Run {
        /// Scenario file (its [plant], [trajectory] and [rt.plant] sections are used).
        #[arg(long)]
        config: PathBuf,
        /// iceoryx2 deployment (default: the scenario's, else "ramp").
        #[arg(long)]
        deployment: Option<String>,
        /// Run this long instead of the scenario's duration_s (0: until SIGINT/SIGTERM).
        #[arg(long)]
        duration: Option<f64>,
        /// Before starting the clock, wait up to this many seconds for a controller to connect.
        #[arg(long, default_value_t = 0.0)]
        wait_controller: f64,
        #[command(flatten)]
        rt: RtArgs,
    },
    /// Set parameters of the running plant: `plant set ZZ1R=8 FV1=0.3`.
    Set {
        /// NAME=VALUE pairs, applied all or none.
        #[arg(required = true)]
        pairs: Vec<String>,
        #[arg(long, default_value = deployment::DEFAULT_DEPLOYMENT)]
        deployment: String,
        /// How long to wait for the plant's answer, s.
        #[arg(long, default_value_t = 3.0)]
        timeout: f64,
    },
    /// Read parameters of the running plant (all when none is named).
    Get {
        names: Vec<String>,
        #[arg(long, default_value = deployment::DEFAULT_DEPLOYMENT)]
        deployment: String,
        #[arg(long, default_value_t = 3.0)]
        timeout: f64,
    },
    /// Offline model check: integrate a torque file (rows t,tau1..taun, one per 1 ms period,
    /// held over it) and print t,q1..qn,qd1..qdn (initial state, then after each period). No
    /// noise, no IPC. `--q0=-0.4,0.2` and `--q0 -0.4,0.2` both work.
    Simulate {
        #[arg(long)]
        torque: PathBuf,
        /// The paper's arm ("planar2", the default) or a URDF file of a serial arm.
        #[arg(long, default_value = "planar2")]
        model: String,
        /// Initial joint positions "q1,…,qn", rad (default zeros).
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        q0: Option<Vec<f64>>,
        /// Initial joint velocities "qd1,…,qdn", rad/s (default zeros).
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        qd0: Option<Vec<f64>>,
        #[arg(long, default_value_t = 4)]
        substeps: u32,
        /// Gravity in the URDF's base frame "gx,gy,gz", m/s² (default 0,0,-9.81).
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        gravity: Option<Vec<f64>>,
        /// NAME=VALUE parameter overrides (planar2: ZZ1R, FV1, …; URDF arms: payload.*).
        #[arg(long = "set")]
        set: Vec<String>,
    },
}

fn main() {
    let cli = Cli::parse();
    if let Err(e) = cli.domain.apply() {
        eprintln!("plant: error: {e}");
        std::process::exit(1);
    }
    let r = match cli.cmd {
        Cmd::Run {
            config,
            deployment,
            duration,
            wait_controller,
            rt,
        } => run(RunArgs {
            config,
            deployment,
            duration,
            wait_controller,
            rt,
        })
        .map(|_| 0),
        Cmd::Set {
            pairs,
            deployment,
            timeout,
        } => param_cli(&deployment, ParamOp::Set, &pairs, timeout),
        Cmd::Get {
            names,
            deployment,
            timeout,
        } => param_cli(&deployment, ParamOp::Get, &names, timeout),
        Cmd::Simulate {
            torque,
            model,
            q0,
            qd0,
            substeps,
            gravity,
            set,
        } => simulate(&SimArgs {
            torque,
            model,
            q0,
            qd0,
            substeps,
            gravity,
            set,
        })
        .map(|_| 0),
    };
    match r {
        Ok(0) => {}
        Ok(code) => std::process::exit(code),
        Err(e) => {
            eprintln!("plant: error: {e:#}");
            std::process::exit(1);
        }
    }
}

/// Exit status of `plant set` / `plant get` when the plant answered neither the request nor
/// the question about its outcome (1 is "rejected").
const EXIT_UNKNOWN: i32 = 3;

type Scenario = ScenarioFile<PlantConfig, toml::Table>;

struct RunArgs {
    config: PathBuf,
    deployment: Option<String>,
    duration: Option<f64>,
    wait_controller: f64,
    rt: RtArgs,
}

/// A validated change for the real-time loop, and its acknowledgement (epoch, effective k).
type Change<const N: usize> = ParamSet<Arm<N>, N>;

fn run(a: RunArgs) -> Result<()> {
    let sc = Scenario::load(&a.config)?;
    let traj = Trajectory::new(&sc.trajectory)
        .map_err(|e| anyhow!("{}: trajectory: {e}", a.config.display()))?;
    let spec = sc
        .plant
        .arm_spec(&scenario::base_dir(&a.config))
        .map_err(|e| anyhow!("{}: plant.{e}", a.config.display()))?;
    let n = spec.joints();
    protocol::with_joints!(n, N => run_n::<N>(a, sc, traj, spec),
        else bail!("{}: the model has {n} joints; this build drives 1 to {}", a.config.display(), protocol::MAX_JOINTS))
}

fn run_n<const N: usize>(a: RunArgs, sc: Scenario, traj: Trajectory, spec: ArmSpec) -> Result<()> {
    let arm = spec
        .build::<N>()
        .map_err(|e| anyhow!("{}: plant.{e}", a.config.display()))?;
    let setup = PlantSetup::new(&sc.plant, arm, &traj, sc.duration_s, sc.seed)
        .map_err(|e| anyhow!("{}: {e}", a.config.display()))?;
    let dep = a
        .deployment
        .or(sc.deployment.clone())
        .unwrap_or_else(|| deployment::DEFAULT_DEPLOYMENT.into());
    let rtc = sc
        .rt()
        .plant
        .with_overrides(&a.rt.overrides())
        .map_err(|e| anyhow!("{}: rt.plant.{e}", a.config.display()))?;
    let duration = a.duration.unwrap_or(sc.duration_s);
    if !(duration.is_finite() && duration >= 0.0) {
        bail!("--duration must be >= 0");
    }
    let cycles: u64 = if duration == 0.0 {
        u64::MAX
    } else {
        (duration / TS).round() as u64
    };

    rt::install_stop_handler();
    let node = deployment::node(&dep, "plant")?;
    deployment::write_pid_file(&dep, "plant");
    let samples = deployment::pubsub::<Sample>(&node, &dep, Role::Samples)?;
    let truth_svc = deployment::pubsub::<Truth>(&node, &dep, Role::Truth)?;
    let commands = deployment::pubsub::<Command>(&node, &dep, Role::Commands)?;
    let sample_ready = deployment::event(&node, &dep, Role::SampleReady)?;
    let command_ready = deployment::event(&node, &dep, Role::CommandReady)?;
    let sample_pub = samples
        .publisher_builder()
        .create()
        .map_err(|e| anyhow!("sample publisher: {e:?}"))?;
    let truth_pub = truth_svc
        .publisher_builder()
        .create()
        .map_err(|e| anyhow!("truth publisher: {e:?}"))?;
    let cmd_sub = commands
        .subscriber_builder()
        .buffer_size(16)
        .create()
        .map_err(|e| anyhow!("command subscriber: {e:?}"))?;
    let notifier = sample_ready
        .notifier_builder()
        .create()
        .map_err(|e| anyhow!("sample notifier: {e:?}"))?;
    let listener = command_ready
        .listener_builder()
        .create()
        .map_err(|e| anyhow!("command listener: {e:?}"))?;
    // SAFETY: the descriptor stays owned by the listener, which outlives every use below.
    let listener_fd = unsafe { listener.file_descriptor().native_handle() };
    deployment::secure(&dep)?;

    // Parameter service in its own thread: validation allocates and formats, the loop must not.
    let (change_tx, change_rx) = mpsc::sync_channel::<Change<N>>(4);
    let (ack_tx, ack_rx) = mpsc::sync_channel::<(u64, u64)>(4);
    let current_k = Arc::new(AtomicU64::new(0));
    let running = Arc::new(AtomicBool::new(true));
    let param_thread = {
        let (dep, params, current_k, running) = (
            dep.clone(),
            setup.params,
            current_k.clone(),
            running.clone(),
        );
        std::thread::Builder::new()
            .name("plant-params".into())
            .spawn(move || param_server(&dep, params, change_tx, ack_rx, current_k, running))
            .context("spawning the parameter thread")?
    };

    if a.wait_controller > 0.0 {
        let until = rt::now_ns() + (a.wait_controller * 1e9) as u64;
        while commands.dynamic_config().number_of_publishers() == 0
            && rt::now_ns() < until
            && !rt::stop_requested()
        {
            std::thread::sleep(Duration::from_millis(5));
        }
        if commands.dynamic_config().number_of_publishers() == 0 {
            eprintln!(
                "plant: no controller connected within {} s; starting anyway",
                a.wait_controller
            );
        }
    }

    let rep = rt::apply(&rtc);
    for r in &rep.refused {
        eprintln!("plant: real-time setting refused, going on without it: {r}");
    }
    eprintln!(
        "plant: deployment {dep}, scenario {}, model {} ({N} joints), {} cycles, wait={:?}, {}",
        sc.display_name(&a.config),
        spec.label(),
        if cycles == u64::MAX {
            "unbounded".to_string()
        } else {
            cycles.to_string()
        },
        rtc.wait,
        rep.summary()
    );

    let mut sim = PlantSim::new(&setup);
    let budget_ns = setup.budget_ns;
    let poll_sleep_ns = rtc.poll_sleep_us * 1000;
    let t0 = rt::now_ns() + 2 * TS_NS;
    let mut stats = LoopStats::default();
    let mut k: u64 = 0;
    while k < cycles && !rt::stop_requested() {
        let t_k = t0 + k * TS_NS;
        rt::sleep_until_ns(t_k);
        // Decided before anything of cycle k is published, so sample and truth both carry it.
        let last = k + 1 >= cycles || rt::stop_requested();
        let end_flag = if last { flags::END_OF_RUN } else { 0 };
        let wake = rt::now_ns();
        stats.max_wake_ns = stats.max_wake_ns.max(wake.saturating_sub(t_k));
        if let Ok(change) = change_rx.try_recv() {
            let ack = sim.install(change);
            let _ = ack_tx.try_send(ack);
        }
        current_k.store(k, Ordering::Relaxed);
        let (m, fl) = sim.measure();
        let truth = sim.truth();
        if let Ok(s) = sample_pub.loan_uninit() {
            let mut out = wire::sample(k, t_k, &m, fl | end_flag);
            out.publish_ns = rt::now_ns();
            let _ = s.write_payload(out).send();
        }
        let _ = notifier.notify();
        let publish_ns = rt::now_ns();

        let deadline = t_k + budget_ns;
        let got = wait_command(
            &cmd_sub,
            &listener,
            listener_fd,
            k,
            deadline,
            rtc.wait,
            poll_sleep_ns,
        );
        let arrival = if got.is_some() { rt::now_ns() } else { 0 };
        let applied_flags = sim.advance(got.as_ref());
        if applied_flags & flags::MISSED != 0 {
            stats.misses += 1;
        }

        if let Ok(s) = truth_pub.loan_uninit() {
            let mut t = Truth {
                k,
                t_k_ns: t_k,
                wake_ns: wake,
                publish_ns,
                cmd_arrival_ns: arrival,
                epoch: sim.epoch(),
                misses: sim.total_misses(),
                flags: applied_flags | (fl & flags::PARAM_CHANGE) | end_flag,
                ..Truth::default()
            };
            let applied = sim.applied_tau();
            wire::truth(&mut t, &truth, &std::array::from_fn(|j| applied[j]));
            t.applied_ns = rt::now_ns();
            let _ = s.write_payload(t).send();
        }
        k += 1;
        if last {
            break;
        }
    }
    running.store(false, Ordering::Relaxed);
    let _ = param_thread.join();
    eprintln!(
        "plant: stopped after {k} cycles: {} deadline misses, worst wake-up {:.1} µs",
        stats.misses,
        stats.max_wake_ns as f64 / 1e3
    );
    // Release our iceoryx2 resources, then remove the deployment's files if we were the last.
    drop((sample_pub, truth_pub, cmd_sub, notifier, listener));
    drop((
        samples,
        truth_svc,
        commands,
        sample_ready,
        command_ready,
        node,
    ));
    deployment::remove_pid_file(&dep, "plant");
    let _ = deployment::remove_if_idle(&dep);
    Ok(())
}

#[derive(Default)]
struct LoopStats {
    misses: u64,
    max_wake_ns: u64,
}

/// Waits until command k is in or the deadline passes, whatever the controller does: every
/// wait is bounded by the deadline itself ([`rt::wait_readable_until`], a high-resolution
/// timeout), never by a peer's message. Older commands (late answers to earlier samples) are
/// drained and dropped; a command for another joint count counts as no command.
fn wait_command<const N: usize>(
    sub: &Subscriber<ipc::Service, Command, ()>,
    listener: &Listener<ipc::Service>,
    listener_fd: i32,
    k: u64,
    deadline: u64,
    mode: WaitMode,
    poll_sleep_ns: u64,
) -> Option<[f64; N]> {
    loop {
        while let Ok(Some(c)) = sub.receive() {
            if c.k == k {
                return wire::command_torque::<N>(&c).ok();
            }
        }
        let now = rt::now_ns();
        if now >= deadline {
            return None;
        }
        match mode {
            WaitMode::Event => {
                if rt::wait_readable_until(listener_fd, deadline) == rt::Woke::Readable {
                    // Drain the event's notifications; the payload is in the subscriber.
                    let _ = listener.try_wait(|_| {});
                }
            }
            WaitMode::Poll => std::hint::spin_loop(),
            WaitMode::SleepPoll => rt::sleep_until_ns((now + poll_sleep_ns).min(deadline)),
        }
    }
}

/// The parameter thread: requests are decided by [`ParamDesk`] (library code); a valid change
/// goes to the 1 ms loop through a bounded channel and is answered only once the loop has taken
/// it (its epoch and the k from which it holds). There is no time-out on that: a change handed
/// to the loop is either installed at its next tick or, if the loop stops first, reported as not
/// applied, so an answer is never contradicted by what the plant does.
fn param_server<const N: usize>(
    dep: &str,
    current: Change<N>,
    change_tx: mpsc::SyncSender<Change<N>>,
    ack_rx: mpsc::Receiver<(u64, u64)>,
    current_k: Arc<AtomicU64>,
    running: Arc<AtomicBool>,
) {
    let result = (|| -> Result<()> {
        let node = deployment::node(dep, "plant-params")?;
        let svc = node
            .service_builder(&deployment::service_name(dep, Role::Params)?)
            .request_response::<ParamRequest, ParamResponse>()
            .open_or_create()
            .map_err(|e| anyhow!("params service: {e:?}"))?;
        let server = svc
            .server_builder()
            .create()
            .map_err(|e| anyhow!("params server: {e:?}"))?;
        deployment::secure(dep)?;
        let mut desk = ParamDesk::new(current);
        while running.load(Ordering::Relaxed) {
            std::thread::sleep(Duration::from_millis(2));
            while let Ok(Some(req)) = server.receive() {
                let resp = match desk.decide(req.payload(), current_k.load(Ordering::Relaxed)) {
                    Decision::Reply(r) => r,
                    Decision::Apply(new) => {
                        while ack_rx.try_recv().is_ok() {}
                        if change_tx.send(new).is_err() {
                            desk.not_applied("the plant loop has stopped")
                        } else {
                            loop {
                                match ack_rx.recv_timeout(Duration::from_millis(100)) {
                                    Ok((ep, k)) => break desk.applied(new, ep, k),
                                    Err(_) if running.load(Ordering::Relaxed) => continue,
                                    // The loop has ended; it may have taken the change last.
                                    Err(_) => match ack_rx.try_recv() {
                                        Ok((ep, k)) => break desk.applied(new, ep, k),
                                        Err(_) => {
                                            break desk.not_applied("the plant loop has stopped")
                                        }
                                    },
                                }
                            }
                        }
                    }
                };
                if let Ok(out) = req.loan_uninit() {
                    let _ = out.write_payload(resp).send();
                }
            }
        }
        Ok(())
    })();
    if let Err(e) = result {
        eprintln!("plant: parameter service unavailable: {e:#}");
    }
}

/// `plant set` / `plant get`: exit 0 accepted, 1 rejected, 3 unknown (plant unreachable).
fn param_cli(dep: &str, op: ParamOp, args: &[String], timeout: f64) -> Result<i32> {
    let mut pairs: Vec<(&str, f64)> = Vec::new();
    for a in args {
        match op {
            ParamOp::Set => {
                let (n, v) = a
                    .split_once('=')
                    .ok_or_else(|| anyhow!("{a:?}: expected NAME=VALUE"))?;
                let v = v
                    .trim()
                    .parse::<f64>()
                    .map_err(|_| anyhow!("{a:?}: {v:?} is not a number"))?;
                pairs.push((n.trim(), v));
            }
            _ => pairs.push((a.as_str(), 0.0)),
        }
    }
    let req = transport::client::build(op, &pairs)?;
    if !(timeout.is_finite() && timeout > 0.0) {
        bail!("--timeout must be > 0");
    }
    let client = transport::client::ParamClient::connect(dep)?;
    let outcome = client.request_exact(&req, Duration::from_secs_f64(timeout));
    drop(client);
    // If the plant is gone too, this short-lived client leaves nothing behind.
    let _ = deployment::remove_if_idle(dep);
    let resp = match outcome? {
        Outcome::Answered(r) => r,
        Outcome::Unreachable => {
            eprintln!(
                "plant: unknown: plant unreachable (no answer to the request nor to the question \
                 about it within {timeout} s); check with `plant get`"
            );
            return Ok(EXIT_UNKNOWN);
        }
    };
    if resp.accepted == 0 {
        bail!("rejected: {}", read_str(&resp.reason));
    }
    match op {
        ParamOp::Set => println!(
            "accepted: holds from k = {} (epoch {})",
            resp.effective_k, resp.epoch
        ),
        _ => println!("# k = {}, epoch {}", resp.effective_k, resp.epoch),
    }
    for i in 0..resp.count as usize {
        println!("{}={}", read_str(&resp.names[i]), resp.values[i]);
    }
    Ok(0)
}

struct SimArgs {
    torque: PathBuf,
    model: String,
    q0: Option<Vec<f64>>,
    qd0: Option<Vec<f64>>,
    substeps: u32,
    gravity: Option<Vec<f64>>,
    set: Vec<String>,
}

fn run_sim<M: dynamics::Manipulator<N>, const N: usize>(
    a: &SimArgs,
    text: &str,
    model: M,
) -> Result<()> {
    if !(1..=1000).contains(&a.substeps) {
        bail!("--substeps must be 1..=1000");
    }
    let mut model = model;
    let pairs = parse_pairs(&a.set)?;
    let names: Vec<(&str, f64)> = pairs.iter().map(|(n, v)| (n.as_str(), *v)).collect();
    let (m, unknown) = dynamics::with_model_params(&model, &names)?;
    if let Some(u) = unknown.first() {
        bail!(
            "--set {u}: unknown parameter (known: {})",
            model.param_names().join(", ")
        );
    }
    model = m;
    let rows = plant::offline::parse_torques(text, N)
        .map_err(|e| anyhow!("{}: {e}", a.torque.display()))?;
    let q0 = plant::offline::initial::<N>("--q0", a.q0.as_deref())?;
    let qd0 = plant::offline::initial::<N>("--qd0", a.qd0.as_deref())?;
    print!(
        "{}",
        plant::offline::simulate(&model, q0, qd0, &rows, TS, a.substeps)
    );
    Ok(())
}

fn parse_pairs(set: &[String]) -> Result<Vec<(String, f64)>> {
    set.iter()
        .map(|s| {
            let (n, v) = s
                .split_once('=')
                .ok_or_else(|| anyhow!("--set {s:?}: expected NAME=VALUE"))?;
            let v: f64 = v
                .trim()
                .parse()
                .map_err(|_| anyhow!("--set {s:?}: {v:?} is not a number"))?;
            Ok((n.trim().to_string(), v))
        })
        .collect()
}

fn simulate(a: &SimArgs) -> Result<()> {
    let text = std::fs::read_to_string(&a.torque)
        .with_context(|| format!("reading {}", a.torque.display()))?;
    if a.model == "planar2" {
        if a.gravity.is_some() {
            bail!("--gravity applies to URDF arms (the paper's arm is horizontal)");
        }
        return run_sim(a, &text, Planar2::default());
    }
    let spec = dynamics::ChainSpec::from_file(std::path::Path::new(&a.model))?;
    let g: [f64; 3] = match &a.gravity {
        None => dynamics::DEFAULT_GRAVITY,
        Some(v) if v.len() == 3 => [v[0], v[1], v[2]],
        Some(v) => bail!("--gravity takes three numbers gx,gy,gz, got {}", v.len()),
    };
    macro_rules! joints {
        ($($n:literal),*) => {
            match spec.joints() {
                $($n => run_sim(a, &text, spec.build::<$n>(g)?),)*
                n => Err(dynamics::UrdfError::TooMany(n, protocol::MAX_JOINTS).into()),
            }
        };
    }
    joints!(1, 2, 3, 4, 5, 6, 7, 8)
}
