//! The controller process: answers each plant sample with a torque command inside the same
//! cycle, and publishes telemetry. The math is `controller::Controller`; this file is wiring.

use anyhow::{anyhow, bail, Result};
use apps::controller_loop::{ControllerLoop, PlantWatch, Verdict};
use apps::settings::SettingsThread;
use apps::RtArgs;
use clap::{Parser, Subcommand};
use controller::{session, Session};
use protocol::ParamOp;
use protocol::PERIOD_S;
use scenario::Trajectory;
use std::path::PathBuf;
use std::sync::atomic::AtomicU64;
use std::sync::Arc;
use transport::deployment;
use transport::ports::ControllerPorts;

#[derive(Parser)]
#[command(
    name = "controller",
    about = "Model-free adaptive controller: modulating-function estimation + adaptive PID, every 1 ms"
)]
struct Cli {
    #[command(flatten)]
    domain: apps::DomainArgs,
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run the controller against the plant of a deployment.
    Run(RunArgs),
    /// Change settings of the running controller: `controller set scheme=tdc gains.pole=15`.
    /// Keys are those of `[controller]` (dotted for tables); a value that is not TOML is a
    /// string. Validated as a whole and applied all or none at a cycle boundary, bumplessly;
    /// a new scheme starts from its defaults. Exit 0 accepted, 1 refused, 3 unknown.
    Set {
        /// KEY=VALUE pairs.
        #[arg(required = true)]
        pairs: Vec<String>,
        /// The deployment whose controller is changed.
        #[arg(long, default_value = deployment::DEFAULT_DEPLOYMENT)]
        deployment: String,
        /// How long to wait for the controller's answer, s.
        #[arg(long, default_value_t = 3.0)]
        timeout: f64,
    },
    /// Print the settings of the running controller (`[controller]` as TOML; only the named
    /// keys when some are given). Exit 0, 1 for an unknown key, 3 unknown (no answer).
    Get {
        /// Keys (dotted for tables: gains.pole); none: every setting.
        keys: Vec<String>,
        /// The deployment whose controller is asked.
        #[arg(long, default_value = deployment::DEFAULT_DEPLOYMENT)]
        deployment: String,
        /// How long to wait for the controller's answer, s.
        #[arg(long, default_value_t = 3.0)]
        timeout: f64,
    },
    /// Magnitude response of the second-derivative weights as an FIR filter at 1 ms (paper Fig. 2),
    /// CSV: freq_hz, then one dB column per family.
    Bode {
        /// sin, poly, fourier, hartley, or all.
        #[arg(long, default_value = "all")]
        family: String,
        /// ℓ (poly: a = b = ℓ).
        #[arg(long, default_value_t = 10.0)]
        l: f64,
        /// Window T, s.
        #[arg(long, default_value_t = 0.1)]
        window: f64,
        /// Frequency step, Hz.
        #[arg(long, default_value_t = 0.5)]
        step: f64,
    },
}

#[derive(clap::Args)]
struct RunArgs {
    /// Scenario file (its [controller], [trajectory] and [rt.controller] sections are used).
    #[arg(long)]
    config: PathBuf,
    /// iceoryx2 deployment (default: the scenario's, else "ramp").
    #[arg(long)]
    deployment: Option<String>,
    #[command(flatten)]
    rt: RtArgs,
    /// Give up if no plant publishes within this many seconds.
    #[arg(long, default_value_t = 10.0)]
    connect_timeout: f64,
    /// When the plant dies or stops, start afresh and wait for the next one instead of
    /// exiting.
    #[arg(long)]
    persist: bool,
}

fn main() {
    let cli = Cli::parse();
    apps::exit_with(
        "controller",
        cli.domain.apply().map(|_| 0).map_err(Into::into),
    );
    let r = match cli.cmd {
        Cmd::Set {
            pairs,
            deployment,
            timeout,
        } => apps::controller_cmd::settings_cli(&deployment, ParamOp::Set, &pairs, timeout),
        Cmd::Get {
            keys,
            deployment,
            timeout,
        } => apps::controller_cmd::settings_cli(&deployment, ParamOp::Get, &keys, timeout),
        Cmd::Run(a) => run(a).map(|e| match e {
            Ended::PlantStopped => 0,
            Ended::PlantDied => 2,
        }),
        Cmd::Bode {
            family,
            l,
            window,
            step,
        } => controller::mf::bode_csv(&family, l, window, step, PERIOD_S)
            .map(|csv| {
                print!("{csv}");
                0
            })
            .map_err(Into::into),
    };
    // docs/design.md §2: a peer that died is said and acted on with a non-zero status (2).
    apps::exit_with("controller", r);
}

type Scenario = session::ControllerScenario;

/// How a run ended without an error.
enum Ended {
    /// The plant exited cleanly (its scenario ended, or it was stopped).
    PlantStopped,
    /// The plant's node is dead: it was killed or crashed.
    PlantDied,
}

fn run(a: RunArgs) -> Result<Ended> {
    let sc = Scenario::load(&a.config)?;
    let traj = Trajectory::new(&sc.trajectory)
        .map_err(|e| anyhow!("{}: trajectory: {e}", a.config.display()))?;
    // Model-free: the joint count is the trajectory's (each sample's count is checked against it).
    let n = traj.joints();
    protocol::with_joints!(n, N => run_n::<N>(sc, traj, a),
        else bail!("{}: {n} joints; this build drives 1 to {}", a.config.display(), protocol::MAX_JOINTS))
}

fn run_n<const N: usize>(sc: Scenario, traj: Trajectory, a: RunArgs) -> Result<Ended> {
    let RunArgs {
        config,
        deployment: dep,
        rt: rt_args,
        connect_timeout,
        persist,
    } = a;
    let (fresh, schedule) = session::build::<N>(&sc, &traj, &scenario::base_dir(&config))
        .map_err(|e| anyhow!("{}: {e}", config.display()))?;
    let window = fresh
        .window_s()
        .map(|w| format!("window {w} s"))
        .unwrap_or_else(|| "no window".into());
    let dep = deployment::resolve_name(dep, sc.deployment.clone());
    let rtc = sc
        .rt()
        .controller
        .with_overrides(&rt_args.overrides())
        .map_err(|e| anyhow!("{}: rt.controller.{e}", config.display()))?;

    rt::install_stop_handler();
    let mut ports = ControllerPorts::open(&dep)?;
    deployment::write_pid_file(&dep, "controller");
    // Spawned before the real-time settings are applied, so the settings thread runs at the
    // normal priority (a thread inherits its creator's policy), as the plant's parameter
    // thread does: its validation and building must never compete with the cycle.
    let next_k = Arc::new(AtomicU64::new(0));
    let (settings, link) = SettingsThread::spawn(&dep, fresh.clone(), next_k.clone())?;
    let rep = rt::apply(&rtc);
    for r in &rep.refused {
        eprintln!("controller: real-time setting refused, going on without it: {r}");
    }
    // Last: the plant starts its clock when it sees a command publisher, so by then memory is
    // locked and the scheduling applied (mlockall alone can take tens of ms).
    ports.start_commanding()?;
    eprintln!(
        "controller: deployment {dep}, {N} joints, scheme {}, {window}, wait={:?}, {}",
        sc.controller.kind(),
        rtc.wait,
        rep.summary()
    );

    let mut lp = ControllerLoop::new(Session::new(fresh, schedule, persist), ports)
        .with_settings(link, next_k);
    let ended = drive(&mut lp, &dep, connect_timeout, persist, &rtc)?;
    log_summary(&lp, persist);
    // Release our iceoryx2 resources, then remove the deployment's files if we were the last.
    drop(lp);
    settings.stop();
    deployment::remove_pid_file(&dep, "controller");
    let _ = deployment::remove_if_idle(&dep);
    Ok(ended)
}

/// The loop: answers each sample until the plant stops or dies (or, with `persist`, forever),
/// judging the plant's silence after 100 ms.
fn drive<const N: usize>(
    lp: &mut ControllerLoop<N>,
    dep: &str,
    connect_timeout: f64,
    persist: bool,
    rtc: &rt::RtConfig,
) -> Result<Ended> {
    let start = rt::now_ns();
    let mut watch = PlantWatch::new(start);
    let poll_sleep_ns = rtc.poll_sleep_us * 1000;
    let ended = loop {
        if rt::stop_requested() {
            break Ended::PlantStopped;
        }
        let got = lp.receive()?;
        if let Some((k, after)) = got.restarted {
            let after = after.map(|k| k.to_string()).unwrap_or_else(|| "-".into());
            eprintln!(
                "controller: a new plant (sample k = {k} after k = {after}); starting afresh"
            );
        }
        if let Some((s, recv, est_ns)) = got.newest {
            watch.heard(recv);
            lp.respond(&s, recv, est_ns);
            continue;
        }
        // Nothing yet: is the plant there at all? Asked only after 100 ms of silence.
        let now = rt::now_ns();
        if !watch.seen_plant && now - start > (connect_timeout * 1e9) as u64 {
            bail!("no plant in deployment {dep:?} within {connect_timeout} s");
        }
        if watch.due(now) {
            let silent_ms = watch.silent_ns(now) as f64 / 1e6;
            match watch.judge(deployment::peer_state(dep, "plant")?, lp.session.plant_ended()) {
                Verdict::Quiet => {}
                Verdict::Stalled => eprintln!(
                    "controller: no sample for {silent_ms:.0} ms, the plant is alive (stopped or stalled); waiting"
                ),
                Verdict::Gone { died } => {
                    let last = lp.session.last_k().map(|k| k.to_string()).unwrap_or_else(|| "-".into());
                    eprintln!(
                        "controller: the plant {} (last sample k = {last}, {silent_ms:.0} ms ago){}",
                        if died { "died" } else { "stopped" },
                        if persist { "; waiting for the next one" } else { "; stopping" }
                    );
                    if !persist {
                        break if died { Ended::PlantDied } else { Ended::PlantStopped };
                    }
                    lp.reset();
                    watch.forget();
                }
            }
        }
        lp.wait(rtc.wait, poll_sleep_ns);
    };
    Ok(ended)
}

/// What the run did, for the log: cycles, plants, commissioning or the given scale, the found
/// scale, the TDE factor, and the controller's own latencies.
fn log_summary<const N: usize>(lp: &ControllerLoop<N>, persist: bool) {
    eprintln!("controller: {} cycles", lp.cycles);
    if persist {
        eprintln!("controller: drove {} plants", lp.plants);
    }
    if let Some(f) = lp.session.controller().commissioned() {
        let s: Vec<String> = f.scale.iter().map(|v| format!("{v:.4}")).collect();
        let p: Vec<String> = f.peak_probe.iter().map(|v| format!("{v:.3}")).collect();
        eprintln!(
            "controller: commissioning: {} cycles ({} blocks of coded torque probes, peak {} N·m{}); closed the loop with diag M̄ = {} kg·m²",
            f.cycles,
            f.blocks,
            p.join(" / "),
            if f.unmeasured > 0 {
                format!(", {} joints not measured: bounded from the probe", f.unmeasured)
            } else {
                String::new()
            },
            s.join(" / ")
        );
    } else if let Some(s) = lp.session.controller().scale() {
        let s: Vec<String> = s.iter().map(|v| format!("{v:.4}")).collect();
        eprintln!(
            "controller: inertia scale given (initial_m): {} kg·m²",
            s.join(" / ")
        );
    }
    if let Some(s) = lp.session.controller().found_scale() {
        let s: Vec<String> = s.iter().map(|v| format!("{v:.4}")).collect();
        eprintln!(
            "controller: joint scale found by the estimator's first second (kg·m²): {}",
            s.join(" / ")
        );
    }
    if let Some(f) = lp.session.controller().m_factor() {
        eprintln!("controller: time-delay N̄: the law's M̄ is {f:.3} × the estimate");
    }
    for (name, h) in [
        ("estimate_solve", &lp.h_estimate),
        ("controller_cycle", &lp.h_cycle),
    ] {
        if !h.is_empty() {
            eprintln!("controller: {name:16} µs  {}", rt::latency::quantiles_us(h));
        }
    }
}
