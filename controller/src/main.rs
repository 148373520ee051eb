//! The controller process: answers each plant sample with a torque command inside the same
//! cycle, and publishes telemetry. The math is `controller::Controller`; this file is wiring.

use anyhow::{anyhow, bail, Result};
use clap::{Parser, Subcommand};
use common::rt::{self, WaitMode};
use common::scenario::ScenarioFile;
use common::trajectory::Trajectory;
use controller::mf::{Family, Weights};
use controller::{Controller, ControllerConfig, Observation};
use hdrhistogram::Histogram;
use iceoryx2::prelude::*;
use plant::config::PlantConfig;
use plant::{PlantSetup, TS};
use protocol::deployment::{self, Role};
use protocol::{Command, Sample, Telemetry, MAX_JOINTS};
use std::path::PathBuf;
use std::time::Duration;

#[derive(Parser)]
#[command(
    name = "controller",
    about = "Model-free adaptive controller: modulating-function estimation + adaptive PID, every 1 ms"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run the controller against the plant of a deployment.
    Run {
        /// Scenario file (its [controller], [trajectory] and [rt.controller] sections are used).
        #[arg(long)]
        config: PathBuf,
        #[arg(long)]
        deployment: Option<String>,
        /// Override the scenario's wait mode.
        #[arg(long)]
        wait: Option<WaitMode>,
        /// Override SCHED_FIFO priority (0: SCHED_OTHER).
        #[arg(long)]
        fifo_priority: Option<i32>,
        #[arg(long)]
        cpu: Option<usize>,
        /// Give up if no plant publishes within this many seconds.
        #[arg(long, default_value_t = 10.0)]
        connect_timeout: f64,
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

fn main() {
    let cli = Cli::parse();
    let r = match cli.cmd {
        Cmd::Run {
            config,
            deployment,
            wait,
            fifo_priority,
            cpu,
            connect_timeout,
        } => run(
            config,
            deployment,
            wait,
            fifo_priority,
            cpu,
            connect_timeout,
        ),
        Cmd::Bode {
            family,
            l,
            window,
            step,
        } => bode(&family, l, window, step),
    };
    if let Err(e) = r {
        eprintln!("controller: error: {e:#}");
        std::process::exit(1);
    }
}

/// The families of `bode`, at ℓ.
pub fn bode_families(name: &str, l: f64) -> Result<Vec<(&'static str, Family)>> {
    let all = controller::mf::fig2_families(l);
    if name == "all" {
        return Ok(all.to_vec());
    }
    all.iter()
        .find(|(n, _)| *n == name)
        .map(|f| vec![*f])
        .ok_or_else(|| anyhow!("unknown family {name:?} (sin, poly, fourier, hartley, all)"))
}

fn bode(family: &str, l: f64, window: f64, step: f64) -> Result<()> {
    if !(window.is_finite() && (0.008..=5.0).contains(&window)) {
        bail!("--window must be in [0.008, 5] s");
    }
    if !(step.is_finite() && step > 0.0 && step <= 100.0) {
        bail!("--step must be in (0, 100] Hz");
    }
    let w = (window / TS).round() as usize;
    let fams = bode_families(family, l)?;
    let weights: Vec<(&str, Weights)> = fams
        .iter()
        .map(|(n, f)| (*n, Weights::new(*f, w, TS)))
        .collect();
    let mut out = String::from("freq_hz");
    for (n, _) in &weights {
        out.push_str(&format!(",{n}_db"));
    }
    out.push('\n');
    let mut f = 0.0;
    while f <= 500.0 + 1e-9 {
        out.push_str(&format!("{f:.3}"));
        for (_, wt) in &weights {
            let m = wt.magnitude(f, TS);
            out.push_str(&format!(",{:.3}", 20.0 * m.max(1e-300).log10()));
        }
        out.push('\n');
        f += step;
    }
    print!("{out}");
    Ok(())
}

type Scenario = ScenarioFile<PlantConfig, ControllerConfig>;

fn hist() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 10_000_000_000, 3).expect("static bounds")
}

fn run(
    config: PathBuf,
    dep: Option<String>,
    wait: Option<WaitMode>,
    fifo: Option<i32>,
    cpu: Option<usize>,
    connect_timeout: f64,
) -> Result<()> {
    let sc = Scenario::load(&config)?;
    let traj = Trajectory::new(&sc.trajectory)
        .map_err(|e| anyhow!("{}: trajectory: {e}", config.display()))?;
    // The true model is only used by the computed-torque bound; the paper's scheme never reads it.
    let plant_setup = PlantSetup::planar2(&sc.plant, &traj, sc.duration_s, sc.seed)
        .map_err(|e| anyhow!("{}: {e}", config.display()))?;
    let mut ctrl = Controller::new(&sc.controller, &traj, TS, plant_setup.params.model)
        .map_err(|e| anyhow!("{}: {e}", config.display()))?;
    let dep = dep
        .or(sc.deployment.clone())
        .unwrap_or_else(|| deployment::DEFAULT_DEPLOYMENT.into());
    let wait = wait.unwrap_or(sc.controller.wait);
    let mut rtc = sc.rt().controller;
    if let Some(p) = fifo {
        rtc.fifo_priority = (p > 0).then_some(p);
    }
    if cpu.is_some() {
        rtc.cpu = cpu;
    }
    rtc.validate()
        .map_err(|e| anyhow!("{}: rt.controller.{e}", config.display()))?;

    rt::install_stop_handler();
    let node = deployment::node(&dep, "controller")?;
    let samples = deployment::pubsub::<Sample>(&node, &dep, Role::Samples)?;
    let commands = deployment::pubsub::<Command>(&node, &dep, Role::Commands)?;
    let telemetry = deployment::pubsub::<Telemetry>(&node, &dep, Role::Telemetry)?;
    let sample_ready = deployment::event(&node, &dep, Role::SampleReady)?;
    let command_ready = deployment::event(&node, &dep, Role::CommandReady)?;
    let sub = samples
        .subscriber_builder()
        .buffer_size(64)
        .create()
        .map_err(|e| anyhow!("sample subscriber: {e:?}"))?;
    let cmd_pub = commands
        .publisher_builder()
        .create()
        .map_err(|e| anyhow!("command publisher: {e:?}"))?;
    let tel_pub = telemetry
        .publisher_builder()
        .create()
        .map_err(|e| anyhow!("telemetry publisher: {e:?}"))?;
    let listener = sample_ready
        .listener_builder()
        .create()
        .map_err(|e| anyhow!("sample listener: {e:?}"))?;
    let notifier = command_ready
        .notifier_builder()
        .create()
        .map_err(|e| anyhow!("command notifier: {e:?}"))?;

    let rep = rt::apply(&rtc);
    for r in &rep.refused {
        eprintln!("controller: real-time setting refused, going on without it: {r}");
    }
    eprintln!(
        "controller: deployment {dep}, scheme {:?}, window {} s, wait={wait:?}, {}",
        sc.controller.scheme,
        ctrl.estimator().window_s(),
        rep.summary()
    );

    let (mut h_est, mut h_cycle) = (hist(), hist());
    let start = rt::now_ns();
    let mut seen_plant = false;
    let mut last_recv: u64 = 0;
    let mut cycles: u64 = 0;
    let poll_sleep_ns = sc.controller.poll_sleep_us.max(1) * 1000;
    'outer: while !rt::stop_requested() {
        // Wait for the next sample.
        let mut newest: Option<Sample> = None;
        let mut est_ns: u64 = 0;
        let mut recv: u64 = 0;
        loop {
            while let Ok(Some(s)) = sub.receive() {
                let s = *s;
                // Every sample feeds the window, in order; only the newest gets a command.
                let n = (s.n as usize).min(MAX_JOINTS);
                if n >= 2 {
                    let t1 = rt::now_ns();
                    recv = t1;
                    ctrl.observe(&Observation {
                        k: s.k,
                        q: [s.q[0], s.q[1]],
                        qd: [s.qd[0], s.qd[1]],
                        tau: [s.tau[0], s.tau[1]],
                    });
                    est_ns = rt::now_ns() - t1;
                    newest = Some(s);
                }
            }
            if newest.is_some() {
                break;
            }
            let now = rt::now_ns();
            if samples.dynamic_config().number_of_publishers() > 0 {
                seen_plant = true;
            } else if seen_plant {
                eprintln!("controller: the plant is gone; stopping");
                break 'outer;
            }
            if !seen_plant && now - start > (connect_timeout * 1e9) as u64 {
                bail!("no plant in deployment {dep:?} within {connect_timeout} s");
            }
            if rt::stop_requested() {
                break 'outer;
            }
            match wait {
                WaitMode::Event => {
                    let _ = listener.timed_wait(|_| {}, Duration::from_millis(50));
                }
                WaitMode::Poll => std::hint::spin_loop(),
                WaitMode::SleepPoll => rt::sleep_until_ns(now + poll_sleep_ns),
            }
        }
        let Some(s) = newest else { continue };
        let out = ctrl.control();
        let compute_ns = rt::now_ns();
        if let Ok(c) = cmd_pub.loan_uninit() {
            let mut cmd = Command {
                k: s.k,
                recv_ns: recv,
                compute_ns,
                send_ns: 0,
                n: 2,
                flags: out.flags,
                ..Command::default()
            };
            cmd.tau[0] = out.tau[0];
            cmd.tau[1] = out.tau[1];
            cmd.send_ns = rt::now_ns();
            let _ = c.write_payload(cmd).send();
        }
        let _ = notifier.notify();
        let sent = rt::now_ns();
        let cycle_ns = sent.saturating_sub(recv);
        let _ = h_est.record(est_ns.max(1));
        let _ = h_cycle.record(cycle_ns.max(1));
        if let Ok(t) = tel_pub.loan_uninit() {
            let mut tel = Telemetry {
                k: s.k,
                t_k_ns: s.t_k_ns,
                recv_ns: recv,
                interarrival_ns: if last_recv == 0 {
                    0
                } else {
                    recv.saturating_sub(last_recv)
                },
                estimate_ns: est_ns,
                cycle_ns,
                n: 2,
                flags: out.flags,
                lost: out.lost,
                cond: out.cond,
                residual: out.residual,
                ..Telemetry::default()
            };
            for j in 0..2 {
                tel.q_ref[j] = out.q_ref[j];
                tel.qd_ref[j] = out.qd_ref[j];
                tel.qdd_ref[j] = out.qdd_ref[j];
                tel.e[j] = out.e[j];
                tel.tau[j] = out.tau[j];
                tel.n_bar[j] = out.n_bar[j];
                for l in 0..2 {
                    tel.m_bar[j * MAX_JOINTS + l] = out.m_bar[(j, l)];
                }
            }
            let _ = t.write_payload(tel).send();
        }
        last_recv = recv;
        cycles += 1;
    }
    let pct = |h: &Histogram<u64>, q: f64| h.value_at_quantile(q) as f64 / 1e3;
    eprintln!("controller: {cycles} cycles");
    for (name, h) in [("estimate_solve", &h_est), ("controller_cycle", &h_cycle)] {
        if !h.is_empty() {
            eprintln!(
                "controller: {name:16} µs  p50 {:8.2}  p99 {:8.2}  p99.9 {:8.2}  max {:8.2}",
                pct(h, 0.5),
                pct(h, 0.99),
                pct(h, 0.999),
                h.max() as f64 / 1e3
            );
        }
    }
    // Release our iceoryx2 resources, then remove the deployment's files if we were the last.
    drop((sub, cmd_pub, tel_pub, listener, notifier));
    drop((
        samples,
        commands,
        telemetry,
        sample_ready,
        command_ready,
        node,
    ));
    let _ = deployment::remove_if_idle(&dep);
    Ok(())
}
