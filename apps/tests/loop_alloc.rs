//! What one full cycle of each process loop allocates: over real iceoryx2 shared memory in one
//! process, with the loop code the binaries run (`apps::plant_loop`, `apps::controller_loop`):
//! the plant's tick (install a change, measure, loan + send sample, notify, receive command, step,
//! send truth) and the controller's (receive sample, unpack, observe, control, pack + send
//! command, notify, telemetry, histograms), with a counting global allocator. Only the blocking
//! waits are left out (a `ppoll` and a `clock_nanosleep`, system calls without a heap); their
//! draining of notifications is in.
//!
//! Measured finding: iceoryx2 0.10's `Publisher::loan_uninit` allocates once per call (the
//! sample's `ChunkMutSharedState` is an `Arc`), so a process cycle with four publishes makes four
//! small heap allocations that are not this project's. The test therefore asserts that the
//! project's code adds nothing: the full cycle allocates exactly as much as the bare iceoryx2
//! calls it makes, counted in the same run (and prints both).
//!
//! The counted cycles include the unhappy paths: a parameter change installed by the tick, and
//! a 30-cycle controller stall (the plant's misses and, from the 20th, its safe torque; then the
//! controller's batch read of the queued samples). The waits' modes are system calls and are not
//! counted here.

use apps::controller_loop::ControllerLoop;
use apps::plant_loop::{CommandWait, ParamLink, PlantLoop};
use controller::{Controller, ControllerConfig, Session};
use plant::config::PlantConfig;
use plant::{PlantSetup, PlantSim, TS};
use protocol::{Command, Sample, Telemetry, Truth};
use scenario::trajectory::{Trajectory, TrajectoryConfig};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use transport::deployment;
use transport::ports::{ControllerPorts, PlantPorts};

use e2e::{ALLOCS, COUNTING};

#[global_allocator]
static GLOBAL: e2e::Counting = e2e::Counting;

#[test]
fn a_plant_tick_and_a_controller_cycle_add_no_allocation_to_iceoryx2s_own() {
    let dep = format!("alloc{}", std::process::id());
    // The processes' own ports and loops (`apps::plant_loop`, `apps::controller_loop`), here
    // in one process: the plant's two half-ticks around the controller's cycle.
    let plant_ports = PlantPorts::open(&dep).unwrap();
    let mut ctrl_ports = ControllerPorts::open(&dep).unwrap();
    ctrl_ports.start_commanding().unwrap();

    let traj = Trajectory::new(&TrajectoryConfig::default()).unwrap();
    let mut pc = PlantConfig::default();
    pc.noise.q.kind = plant::config::NoiseKindConfig::Hp30;
    pc.noise.tau.kind = plant::config::NoiseKindConfig::Hp30;
    let setup = PlantSetup::planar2(&pc, &traj, 10.0, 3).unwrap();
    // The command is always in before the plant looks (the controller ran first), so the
    // deadline is never waited for: no blocking system call is measured.
    let wait = CommandWait {
        mode: rt::WaitMode::Event,
        budget_ns: 1_000_000,
        poll_sleep_ns: 0,
    };
    let current_k = Arc::new(AtomicU64::new(0));
    // A parameter change (a payload) handed to the loop as the parameter thread hands it: built
    // and validated outside, installed by the tick.
    let mut change = Some(
        PlantSim::new(&setup)
            .params()
            .with(&[("ZZ1R", 8.0)])
            .unwrap(),
    );
    let (change_tx, changes) = std::sync::mpsc::sync_channel(1);
    let (acks, ack_rx) = std::sync::mpsc::sync_channel(4);
    let link = ParamLink { changes, acks };
    let mut plant = PlantLoop::new(
        PlantSim::new(&setup),
        plant_ports,
        wait,
        Some(link),
        current_k,
    );
    let cfg: ControllerConfig = toml::from_str("window_s = 0.2").unwrap();
    let ctrl = Controller::<2>::new(&cfg, &traj, TS, None).unwrap();
    let mut ctl = ControllerLoop::new(Session::new(ctrl, None, false), ctrl_ports);

    // `answer = false`: the controller is stalled for that cycle (its samples queue up; the
    // plant misses the deadline, and from the K-th miss applies the safe torque).
    let mut cycle = |k: u64, answer: bool| -> bool {
        let t_k = k * 1_000_000;
        let released = plant.release(k, t_k, t_k, false);
        if !answer {
            plant.complete(&released);
            return false;
        }
        // What the controller's wait does with the notification, without the wait.
        ctl.ports.sample_ready.drain();
        let got = ctl.receive().expect("two-joint samples");
        let answered = match got.newest {
            Some((s, recv, est)) => {
                ctl.respond(&s, recv, est);
                s.k == k
            }
            None => false,
        };
        let misses = plant.stats.misses;
        plant.ports.command_ready.drain();
        plant.complete(&released);
        answered && plant.stats.misses == misses
    };
    // Warm-up: the window fills, iceoryx2 sets up its connections.
    for k in 0..500 {
        assert!(cycle(k, true), "cycle {k} went unanswered");
    }
    // Counted: 3000 cycles with a parameter change installed at k = 1000 and the controller
    // stalled for the 30 cycles from k = 2000 (a batch of queued samples read at the end).
    let stalled = 2000u64..2030;
    COUNTING.store(true, Ordering::SeqCst);
    let mut unanswered = 0;
    for k in 500..3500 {
        if k == 1000 {
            if let Some(c) = change.take() {
                change_tx.try_send(c).expect("the change is handed over");
            }
        }
        let answer = !stalled.contains(&k);
        if !cycle(k, answer) && answer {
            unanswered += 1;
        }
    }
    COUNTING.store(false, Ordering::SeqCst);
    let full = ALLOCS.swap(0, Ordering::SeqCst);
    assert_eq!(ctl.cycles, 3500 - (stalled.end - stalled.start));
    let (misses, longest) = (plant.stats.misses, plant.stats.longest_miss_run);
    let ack = ack_rx
        .try_recv()
        .expect("the change was installed and acknowledged");

    // The same iceoryx2 calls on the same ports, with default payloads and none of the
    // project's code.
    let (pp, cp) = (&plant.ports, &ctl.ports);
    let c_pub = cp.commands.as_ref().unwrap();
    let bare = |k: u64, answer: bool| {
        if let Ok(s) = pp.samples.loan_uninit() {
            let _ = s
                .write_payload(Sample {
                    k,
                    ..Sample::default()
                })
                .send();
        }
        let _ = pp.sample_ready.notify();
        // the controller answers the newest of what it has received, once
        let mut got = false;
        if answer {
            cp.sample_ready.drain();
            while let Ok(Some(_)) = cp.samples.receive() {
                got = true;
            }
        }
        if got {
            if let Ok(c) = c_pub.loan_uninit() {
                let _ = c
                    .write_payload(Command {
                        k,
                        ..Command::default()
                    })
                    .send();
            }
            let _ = cp.command_ready.notify();
            if let Ok(c) = cp.telemetry.loan_uninit() {
                let _ = c.write_payload(Telemetry::default()).send();
            }
        }
        pp.command_ready.drain();
        while let Ok(Some(_)) = pp.commands.receive() {}
        if let Ok(g) = pp.truth.loan_uninit() {
            let _ = g.write_payload(Truth::default()).send();
        }
    };
    for k in 0..500 {
        bare(k, true);
    }
    COUNTING.store(true, Ordering::SeqCst);
    for k in 500..3500 {
        bare(k, !stalled.contains(&k));
    }
    COUNTING.store(false, Ordering::SeqCst);
    let iox = ALLOCS.load(Ordering::SeqCst);
    drop((plant, ctl));
    let _ = deployment::remove_if_idle(&dep);
    eprintln!(
        "3000 process-loop cycles: {full} heap allocations; the bare iceoryx2 calls: {iox} \
         ({:.1} per cycle, from Publisher::loan_uninit)",
        iox as f64 / 3000.0
    );
    assert_eq!(
        unanswered, 0,
        "cycles the controller was not stalled for went unanswered"
    );
    assert_eq!(
        misses,
        (stalled.end - stalled.start),
        "the stall's misses, exactly"
    );
    assert!(
        longest >= 20,
        "a miss run of {longest}: no safe-torque period"
    );
    assert!(
        (1000..=1001).contains(&ack.1),
        "the change held from k = {}",
        ack.1
    );
    assert_eq!(
        full, iox,
        "the project's code allocates inside the process loop"
    );
}
