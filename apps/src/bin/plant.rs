//! The plant process: owns the 1 kHz clock, publishes samples, applies commands, serves
//! parameter requests. The physics is `plant::PlantSim`; this file is wiring.

use anyhow::{anyhow, bail, Context, Result};
use apps::params::ParamThread;
use apps::plant_cmd::{self, SimArgs};
use apps::plant_loop::{CommandWait, PlantLoop};
use apps::RtArgs;
use clap::{Parser, Subcommand};
use plant::config::PlantConfig;
use plant::sim::{PlantSim, TS, TS_NS};
use plant::ArmSpec;
use plant::PlantSetup;
use protocol::ParamOp;
use scenario::{ScenarioFile, Trajectory};
use std::path::PathBuf;
use std::sync::atomic::AtomicU64;
use std::sync::Arc;
use std::time::Duration;
use transport::deployment;
use transport::ports::PlantPorts;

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
    Run(RunArgs),
    /// Set parameters of the running plant: `plant set ZZ1R=8 FV1=0.3`.
    Set {
        /// NAME=VALUE pairs, applied all or none.
        #[arg(required = true)]
        pairs: Vec<String>,
        /// The deployment whose plant is changed.
        #[arg(long, default_value = deployment::DEFAULT_DEPLOYMENT)]
        deployment: String,
        /// How long to wait for the plant's answer, s.
        #[arg(long, default_value_t = 3.0)]
        timeout: f64,
    },
    /// Read parameters of the running plant (all when none is named).
    Get {
        /// Parameter names (case-insensitive); none: every parameter.
        names: Vec<String>,
        /// The deployment whose plant is asked.
        #[arg(long, default_value = deployment::DEFAULT_DEPLOYMENT)]
        deployment: String,
        /// How long to wait for the plant's answer, s.
        #[arg(long, default_value_t = 3.0)]
        timeout: f64,
    },
    /// Offline model check: integrate a torque file (rows t,tau1..taun, one per 1 ms period,
    /// held over it) and print t,q1..qn,qd1..qdn (initial state, then after each period). No
    /// noise, no IPC. `--q0=-0.4,0.2` and `--q0 -0.4,0.2` both work.
    Simulate(SimArgs),
    /// Print the chain a URDF reduces to: its joints (type, axis, limits, damping, friction,
    /// armature), the joints locked and at what value, the links merged into each body, the
    /// moving mass, and any warnings. `plant run`, `plant simulate` and the controller follow
    /// exactly this chain.
    Describe(plant_cmd::DescribeArgs),
}

fn main() {
    let cli = Cli::parse();
    apps::exit_with("plant", cli.domain.apply().map(|_| 0).map_err(Into::into));
    let r = match cli.cmd {
        Cmd::Run(a) => run(a).map(|_| 0),
        Cmd::Set {
            pairs,
            deployment,
            timeout,
        } => plant_cmd::param_cli(&deployment, ParamOp::Set, &pairs, timeout),
        Cmd::Get {
            names,
            deployment,
            timeout,
        } => plant_cmd::param_cli(&deployment, ParamOp::Get, &names, timeout),
        Cmd::Simulate(a) => plant_cmd::simulate(&a).map(|_| 0),
        Cmd::Describe(a) => plant_cmd::describe(&a).map(|_| 0),
    };
    apps::exit_with("plant", r);
}

type Scenario = ScenarioFile<PlantConfig, toml::Table>;

#[derive(clap::Args)]
struct RunArgs {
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
}

fn run(a: RunArgs) -> Result<()> {
    let sc = Scenario::load(&a.config)?;
    let traj = Trajectory::new(&sc.trajectory)
        .map_err(|e| anyhow!("{}: trajectory: {e}", a.config.display()))?;
    let spec = sc
        .plant
        .arm_spec(&scenario::base_dir(&a.config))
        .map_err(|e| anyhow!("{}: plant.{e}", a.config.display()))?;
    if let ArmSpec::Urdf { spec: chain, .. } = &spec {
        for w in &chain.warnings {
            eprintln!("plant: warning: {w}");
        }
    }
    let n = spec.joints();
    protocol::with_joints!(n, N => run_n::<N>(a, sc, traj, spec),
        else bail!("{}: the model has {n} joints; this build drives 1 to {}", a.config.display(), protocol::MAX_JOINTS))
}

fn run_n<const N: usize>(a: RunArgs, sc: Scenario, traj: Trajectory, spec: ArmSpec) -> Result<()> {
    let arm = spec
        .build::<N>()
        .map_err(|e| anyhow!("{}: plant.{e}", a.config.display()))?;
    let setup = PlantSetup::new(&sc.plant, arm, &traj, sc.duration_s, sc.seed)
        .map_err(|e| anyhow!("{}: {e}", a.config.display()))?
        .on(spec.engine(), &sc.plant);
    for n in &setup.notes {
        // The engine's account of itself is information; the rest (too few substeps) warns.
        let what = if n.contains("below the") {
            "warning: "
        } else {
            ""
        };
        eprintln!("plant: {what}{n}");
    }
    let dep = deployment::resolve_name(a.deployment, sc.deployment.clone());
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
    let ports = PlantPorts::open(&dep)?;
    deployment::write_pid_file(&dep, "plant");
    let current_k = Arc::new(AtomicU64::new(0));
    let (params, link) = ParamThread::spawn(&dep, setup.params, current_k.clone())
        .context("spawning the parameter thread")?;
    if a.wait_controller > 0.0 {
        let until = rt::now_ns() + (a.wait_controller * 1e9) as u64;
        while ports.controllers() == 0 && rt::now_ns() < until && !rt::stop_requested() {
            std::thread::sleep(Duration::from_millis(5));
        }
        if ports.controllers() == 0 {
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
    let n_cycles = if cycles == u64::MAX {
        "unbounded".into()
    } else {
        cycles.to_string()
    };
    eprintln!(
        "plant: deployment {dep}, scenario {}, model {} ({N} joints, {} RK4 substeps), {n_cycles} cycles, wait={:?}, {}",
        sc.display_name(&a.config),
        spec.label(),
        setup.substeps,
        rtc.wait,
        rep.summary()
    );
    eprintln!(
        "plant: safe torque after {} consecutive misses: τ = −D q̇, D = {} N·m·s/rad{}",
        setup.max_misses,
        setup
            .params
            .safe_damping
            .iter()
            .map(|d| format!("{d:.4}"))
            .collect::<Vec<_>>()
            .join(" / "),
        if sc.plant.safety.safe_damping.is_none() {
            " (each joint's inertia at q0 over 50 ms)"
        } else {
            ""
        }
    );

    let wait = CommandWait {
        mode: rtc.wait,
        budget_ns: setup.budget_ns,
        poll_sleep_ns: rtc.poll_sleep_us * 1000,
    };
    let mut lp = PlantLoop::new(PlantSim::new(&setup), ports, wait, Some(link), current_k);
    let t0 = rt::now_ns() + 2 * TS_NS;
    let mut k: u64 = 0;
    // A stop request always ends with one more cycle marked END_OF_RUN (the loop does not
    // test for it before that cycle): a stop that arrives while a tick sleeps would otherwise
    // end the run without it, and the controller would take the plant for dead.
    while k < cycles {
        // Decided before anything of cycle k is published, so sample and truth both carry it.
        let last = k + 1 >= cycles || rt::stop_requested();
        lp.tick(k, t0 + k * TS_NS, last);
        k += 1;
        if last {
            break;
        }
    }
    params.stop();
    closing_lines(k, &lp.stats);
    // Release our iceoryx2 resources, then remove the deployment's files if we were the last.
    drop(lp);
    deployment::remove_pid_file(&dep, "plant");
    let _ = deployment::remove_if_idle(&dep);
    Ok(())
}

/// The plant's closing lines: its cycles and deadline misses (the tests read this line), and
/// what MuJoCo warned, if it did.
fn closing_lines(k: u64, stats: &apps::plant_loop::LoopStats) {
    eprintln!(
        "plant: stopped after {k} cycles: {} deadline misses (longest run {}), worst wake-up {:.1} µs",
        stats.misses,
        stats.longest_miss_run,
        stats.max_wake_ns as f64 / 1e3
    );
    #[cfg(feature = "mujoco")]
    if let Some(l) = dynamics::mujoco::warnings_line("plant") {
        eprintln!("{l}");
    }
}
