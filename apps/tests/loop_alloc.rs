//! What one full cycle of each process loop allocates: over real iceoryx2 shared memory in one
//! process, the plant's tick (measure, loan + send sample, notify, receive command, step, send
//! truth) and the controller's (receive sample, unpack, observe, control, pack + send command
//! and telemetry), with a counting global allocator. Only the blocking waits are left out (a
//! `ppoll` and a `clock_nanosleep`, system calls without a heap).
//!
//! Measured finding: iceoryx2 0.10's `Publisher::loan_uninit` allocates once per call (the
//! sample's `ChunkMutSharedState` is an `Arc`), so a process cycle with four publishes makes four
//! small heap allocations that are not this project's. The test therefore asserts that the
//! project's code adds nothing: the full cycle allocates exactly as much as the bare iceoryx2
//! calls it makes, counted in the same run (and prints both).

use controller::wire::{self as cwire, CycleTimes};
use controller::{Controller, ControllerConfig};
use plant::config::PlantConfig;
use plant::{wire as pwire, PlantSetup, PlantSim, TS};
use protocol::{Command, Sample, Telemetry, Truth};
use scenario::trajectory::{Trajectory, TrajectoryConfig};
use std::sync::atomic::Ordering;
use transport::deployment::{self, Role};

use e2e::{ALLOCS, COUNTING};

#[global_allocator]
static GLOBAL: e2e::Counting = e2e::Counting;

#[test]
fn a_plant_tick_and_a_controller_cycle_add_no_allocation_to_iceoryx2s_own() {
    let dep = format!("alloc{}", std::process::id());
    let node = deployment::node(&dep, "alloc-test").unwrap();
    let samples = deployment::pubsub::<Sample>(&node, &dep, Role::Samples).unwrap();
    let commands = deployment::pubsub::<Command>(&node, &dep, Role::Commands).unwrap();
    let telemetry = deployment::pubsub::<Telemetry>(&node, &dep, Role::Telemetry).unwrap();
    let truth = deployment::pubsub::<Truth>(&node, &dep, Role::Truth).unwrap();
    let ready = deployment::event(&node, &dep, Role::SampleReady).unwrap();
    let s_pub = samples.publisher_builder().create().unwrap();
    let s_sub = samples
        .subscriber_builder()
        .buffer_size(64)
        .create()
        .unwrap();
    let c_pub = commands.publisher_builder().create().unwrap();
    let c_sub = commands
        .subscriber_builder()
        .buffer_size(16)
        .create()
        .unwrap();
    let t_pub = telemetry.publisher_builder().create().unwrap();
    let g_pub = truth.publisher_builder().create().unwrap();
    let notifier = ready.notifier_builder().create().unwrap();
    let listener = ready.listener_builder().create().unwrap();

    let traj = Trajectory::new(&TrajectoryConfig::default()).unwrap();
    let mut pc = PlantConfig::default();
    pc.noise.q.kind = plant::config::NoiseKindConfig::Hp30;
    pc.noise.tau.kind = plant::config::NoiseKindConfig::Hp30;
    let setup = PlantSetup::planar2(&pc, &traj, 10.0, 3).unwrap();
    let mut plant = PlantSim::new(&setup);
    let cfg: ControllerConfig = toml::from_str("window_s = 0.2").unwrap();
    let mut ctrl = Controller::new(&cfg, &traj, TS, None).unwrap();

    let mut cycle = |k: u64| -> bool {
        // Plant: sample k out.
        let (m, fl) = plant.measure();
        let state = plant.truth();
        if let Ok(s) = s_pub.loan_uninit() {
            let _ = s
                .write_payload(pwire::sample(k, k * 1_000_000, &m, fl))
                .send();
        }
        let _ = notifier.notify();
        // Controller: sample k in, command and telemetry out.
        let _ = listener.try_wait(|_| {});
        let mut answered = false;
        while let Ok(Some(s)) = s_sub.receive() {
            let obs = cwire::observation::<2>(&s).expect("two joints");
            ctrl.observe(&obs);
            let out = ctrl.control();
            let t = CycleTimes::default();
            if let Ok(c) = c_pub.loan_uninit() {
                let _ = c.write_payload(cwire::command(&out, &t)).send();
            }
            if let Ok(c) = t_pub.loan_uninit() {
                let _ = c.write_payload(cwire::telemetry(&out, &t)).send();
            }
            answered = true;
        }
        // Plant: command k in, step, truth k out.
        let mut tau = None;
        while let Ok(Some(c)) = c_sub.receive() {
            if c.k == k {
                tau = pwire::command_torque::<2>(&c).ok();
            }
        }
        plant.advance(tau.as_ref());
        if let Ok(g) = g_pub.loan_uninit() {
            let mut t = Truth {
                k,
                ..Truth::default()
            };
            let applied = plant.applied_tau();
            pwire::truth(&mut t, &state, &[applied[0], applied[1]]);
            let _ = g.write_payload(t).send();
        }
        answered && tau.is_some()
    };
    // Warm-up: the window fills, iceoryx2 sets up its connections.
    for k in 0..500 {
        assert!(cycle(k), "cycle {k} went unanswered");
    }
    COUNTING.store(true, Ordering::SeqCst);
    let mut all = true;
    for k in 500..3500 {
        all &= cycle(k);
    }
    COUNTING.store(false, Ordering::SeqCst);
    let full = ALLOCS.swap(0, Ordering::SeqCst);

    // The same iceoryx2 calls with default payloads and none of the project's code.
    let bare = |k: u64| {
        if let Ok(s) = s_pub.loan_uninit() {
            let _ = s
                .write_payload(Sample {
                    k,
                    ..Sample::default()
                })
                .send();
        }
        let _ = notifier.notify();
        let _ = listener.try_wait(|_| {});
        while let Ok(Some(_)) = s_sub.receive() {
            if let Ok(c) = c_pub.loan_uninit() {
                let _ = c
                    .write_payload(Command {
                        k,
                        ..Command::default()
                    })
                    .send();
            }
            if let Ok(c) = t_pub.loan_uninit() {
                let _ = c.write_payload(Telemetry::default()).send();
            }
        }
        while let Ok(Some(_)) = c_sub.receive() {}
        if let Ok(g) = g_pub.loan_uninit() {
            let _ = g.write_payload(Truth::default()).send();
        }
    };
    for k in 0..500 {
        bare(k);
    }
    COUNTING.store(true, Ordering::SeqCst);
    for k in 500..3500 {
        bare(k);
    }
    COUNTING.store(false, Ordering::SeqCst);
    let iox = ALLOCS.load(Ordering::SeqCst);
    drop((s_pub, s_sub, c_pub, c_sub, t_pub, g_pub, notifier, listener));
    drop((samples, commands, telemetry, truth, ready, node));
    let _ = deployment::remove_if_idle(&dep);
    eprintln!(
        "3000 process-loop cycles: {full} heap allocations; the bare iceoryx2 calls: {iox} \
         ({:.1} per cycle, from Publisher::loan_uninit)",
        iox as f64 / 3000.0
    );
    assert!(all, "every cycle was answered");
    assert_eq!(
        full, iox,
        "the project's code allocates inside the process loop"
    );
}
