//! The controller process: answers each plant sample with a torque command inside the same
//! cycle, and publishes telemetry. The math is `controller::Controller`; this file is wiring.

use anyhow::{anyhow, bail, Result};
use apps::RtArgs;
use clap::{Parser, Subcommand};
use controller::mf::{Family, Weights};
use controller::wire::{self, CycleTimes};
use controller::{session, Session, Took};
use hdrhistogram::Histogram;
use iceoryx2::prelude::*;
use protocol::{Command, Sample, Telemetry, PERIOD_NS, PERIOD_S};
use rt::{self, WaitMode};
use scenario::Trajectory;
use std::path::PathBuf;
use transport::deployment::{self, PeerState, Role};

/// How long the sample stream may be silent before the controller asks whether the plant lives.
const SILENCE_NS: u64 = 100 * PERIOD_NS;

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
    Run {
        /// Scenario file (its [controller], [trajectory] and [rt.controller] sections are used).
        #[arg(long)]
        config: PathBuf,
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
    if let Err(e) = cli.domain.apply() {
        eprintln!("controller: error: {e}");
        std::process::exit(1);
    }
    let r = match cli.cmd {
        Cmd::Run {
            config,
            deployment,
            rt,
            connect_timeout,
            persist,
        } => run(config, deployment, rt, connect_timeout, persist),
        Cmd::Bode {
            family,
            l,
            window,
            step,
        } => bode(&family, l, window, step).map(|_| Ended::PlantStopped),
    };
    match r {
        Ok(Ended::PlantStopped) => {}
        // SPEC §2.6: a peer that died is said and acted on with a non-zero status.
        Ok(Ended::PlantDied) => std::process::exit(2),
        Err(e) => {
            eprintln!("controller: error: {e:#}");
            std::process::exit(1);
        }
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
    let w = (window / PERIOD_S).round() as usize;
    let fams = bode_families(family, l)?;
    let weights: Vec<(&str, Weights)> = fams
        .iter()
        .map(|(n, f)| (*n, Weights::new(*f, w, PERIOD_S)))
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
            let m = wt.magnitude(f, PERIOD_S);
            out.push_str(&format!(",{:.3}", 20.0 * m.max(1e-300).log10()));
        }
        out.push('\n');
        f += step;
    }
    print!("{out}");
    Ok(())
}

type Scenario = session::ControllerScenario;

fn hist() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 10_000_000_000, 3).expect("static bounds")
}

/// How a run ended without an error.
enum Ended {
    /// The plant exited cleanly (its scenario ended, or it was stopped).
    PlantStopped,
    /// The plant's node is dead: it was killed or crashed.
    PlantDied,
}

fn run(
    config: PathBuf,
    dep: Option<String>,
    rt_args: RtArgs,
    connect_timeout: f64,
    persist: bool,
) -> Result<Ended> {
    let sc = Scenario::load(&config)?;
    let traj = Trajectory::new(&sc.trajectory)
        .map_err(|e| anyhow!("{}: trajectory: {e}", config.display()))?;
    // Model-free: the joint count is the trajectory's (each sample's count is checked against it).
    let n = traj.joints();
    protocol::with_joints!(n, N => run_n::<N>(sc, traj, config, dep, rt_args, connect_timeout, persist),
        else bail!("{}: {n} joints; this build drives 1 to {}", config.display(), protocol::MAX_JOINTS))
}

fn run_n<const N: usize>(
    sc: Scenario,
    traj: Trajectory,
    config: PathBuf,
    dep: Option<String>,
    rt_args: RtArgs,
    connect_timeout: f64,
    persist: bool,
) -> Result<Ended> {
    let (fresh, schedule) = session::build::<N>(&sc, &traj, &scenario::base_dir(&config))
        .map_err(|e| anyhow!("{}: {e}", config.display()))?;
    let window_s = fresh.estimator().window_s();
    let dep = dep
        .or(sc.deployment.clone())
        .unwrap_or_else(|| deployment::DEFAULT_DEPLOYMENT.into());
    let rtc = sc
        .rt()
        .controller
        .with_overrides(&rt_args.overrides())
        .map_err(|e| anyhow!("{}: rt.controller.{e}", config.display()))?;

    rt::install_stop_handler();
    let node = deployment::node(&dep, "controller")?;
    deployment::write_pid_file(&dep, "controller");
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
    let tel_pub = telemetry
        .publisher_builder()
        .create()
        .map_err(|e| anyhow!("telemetry publisher: {e:?}"))?;
    let listener = sample_ready
        .listener_builder()
        .create()
        .map_err(|e| anyhow!("sample listener: {e:?}"))?;
    // SAFETY: the descriptor stays owned by the listener, which outlives every use below.
    let listener_fd = unsafe { listener.file_descriptor().native_handle() };
    let notifier = command_ready
        .notifier_builder()
        .create()
        .map_err(|e| anyhow!("command notifier: {e:?}"))?;

    deployment::secure(&dep)?;
    let rep = rt::apply(&rtc);
    for r in &rep.refused {
        eprintln!("controller: real-time setting refused, going on without it: {r}");
    }
    // The command publisher comes last: the plant starts its clock when it sees one, so by then
    // memory is locked and the scheduling applied (mlockall alone can take tens of ms).
    let cmd_pub = commands
        .publisher_builder()
        .create()
        .map_err(|e| anyhow!("command publisher: {e:?}"))?;
    eprintln!(
        "controller: deployment {dep}, {N} joints, scheme {:?}, window {} s, wait={:?}, {}",
        sc.controller.scheme,
        window_s,
        rtc.wait,
        rep.summary()
    );

    let mut session = Session::new(fresh, schedule, persist);
    let (mut h_est, mut h_cycle) = (hist(), hist());
    let start = rt::now_ns();
    let mut seen_plant = false;
    let mut last_sample_ns = start;
    let mut last_check_ns = start;
    let mut said_silent = false;
    let mut last_recv: u64 = 0;
    let mut cycles: u64 = 0;
    // The plant's last sample says it ended (`Session::plant_ended`); streams that stop without
    // it mean the plant died (its node may already have been cleaned up by another process, so
    // Absent alone proves nothing).
    let poll_sleep_ns = rtc.poll_sleep_us * 1000;
    let ended = 'outer: loop {
        if rt::stop_requested() {
            break Ended::PlantStopped;
        }
        // Every queued sample feeds the window, in order; only the newest gets a command.
        let mut newest: Option<Sample> = None;
        let (mut est_ns, mut recv) = (0u64, 0u64);
        while let Ok(Some(s)) = sub.receive() {
            let s = *s;
            let obs = match wire::observation::<N>(&s) {
                Ok(o) => o,
                Err(e) => bail!("sample k = {}: {e}; refusing to drive it", s.k),
            };
            let t1 = rt::now_ns();
            recv = t1;
            let took = session.take(&obs, s.flags);
            est_ns = rt::now_ns() - t1;
            match took {
                Took::Observed => {}
                Took::Stale => continue,
                Took::Restarted { after_k } => {
                    eprintln!(
                        "controller: a new plant (sample k = {} after k = {}); starting afresh",
                        s.k,
                        after_k.map(|k| k.to_string()).unwrap_or_else(|| "-".into())
                    );
                    (last_recv, said_silent) = (0, false);
                }
            }
            newest = Some(s);
        }
        let Some(s) = newest else {
            // Nothing yet: is the plant there at all? Asked only after 100 ms of silence.
            let now = rt::now_ns();
            if !seen_plant && now - start > (connect_timeout * 1e9) as u64 {
                bail!("no plant in deployment {dep:?} within {connect_timeout} s");
            }
            if now - last_sample_ns >= SILENCE_NS && now - last_check_ns >= SILENCE_NS {
                last_check_ns = now;
                let state = deployment::peer_state(&dep, "plant")?;
                if seen_plant && state != PeerState::Alive {
                    let died = state == PeerState::Dead || !session.plant_ended();
                    eprintln!(
                        "controller: the plant {} (last sample k = {}, {:.0} ms ago){}",
                        if died { "died" } else { "stopped" },
                        session
                            .last_k()
                            .map(|k| k.to_string())
                            .unwrap_or_else(|| "-".into()),
                        (now - last_sample_ns) as f64 / 1e6,
                        if persist {
                            "; waiting for the next one"
                        } else {
                            "; stopping"
                        }
                    );
                    if !persist {
                        break 'outer if died {
                            Ended::PlantDied
                        } else {
                            Ended::PlantStopped
                        };
                    }
                    // A new plant starts at k = 0 with a new trajectory clock: start afresh.
                    session.reset();
                    (seen_plant, last_recv, said_silent) = (false, 0, false);
                } else if seen_plant && !said_silent {
                    said_silent = true;
                    eprintln!(
                        "controller: no sample for {:.0} ms, the plant is alive (stopped or stalled); waiting",
                        (now - last_sample_ns) as f64 / 1e6
                    );
                }
            }
            // Bounded waits: a stop signal or a dead peer is seen within a period.
            match rtc.wait {
                WaitMode::Event => {
                    if rt::wait_readable_until(listener_fd, now + PERIOD_NS) == rt::Woke::Readable {
                        let _ = listener.try_wait(|_| {});
                    }
                }
                WaitMode::Poll => std::hint::spin_loop(),
                WaitMode::SleepPoll => rt::sleep_until_ns(now + poll_sleep_ns),
            }
            continue;
        };
        seen_plant = true;
        said_silent = false;
        last_sample_ns = recv;
        let out = session.control();
        let mut times = CycleTimes {
            t_k_ns: s.t_k_ns,
            recv_ns: recv,
            compute_ns: rt::now_ns(),
            send_ns: 0,
            interarrival_ns: if last_recv == 0 {
                0
            } else {
                recv.saturating_sub(last_recv)
            },
            estimate_ns: est_ns,
        };
        if let Ok(c) = cmd_pub.loan_uninit() {
            times.send_ns = rt::now_ns();
            let _ = c.write_payload(wire::command(&out, &times)).send();
        }
        let _ = notifier.notify();
        let sent = rt::now_ns();
        times.send_ns = sent;
        let _ = h_est.record(est_ns.max(1));
        let _ = h_cycle.record(sent.saturating_sub(recv).max(1));
        if let Ok(t) = tel_pub.loan_uninit() {
            let _ = t.write_payload(wire::telemetry(&out, &times)).send();
        }
        last_recv = recv;
        cycles += 1;
    };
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
    deployment::remove_pid_file(&dep, "controller");
    let _ = deployment::remove_if_idle(&dep);
    Ok(ended)
}
