//! The machine's floors that `monitor bench` puts beside the loop: the bare transport (a 64-byte
//! ping-pong between two processes at 1 ms, over iceoryx2 busy-poll and blocking events and over a
//! Unix datagram socket) and the timer (cyclictest-like, at the plant's SCHED_FIFO priority).

use super::hist;
use anyhow::{anyhow, bail, Result};
use hdrhistogram::Histogram;
use iceoryx2::prelude::*;
use protocol::{BenchPing, PERIOD_NS};
use rt::{self, RtConfig};
use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::time::Duration;
use transport::deployment::{self, Event, PubSub, Role};
use transport::ports::{Pub, Sub};

/// Which end of the ping-pong a process is.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Side {
    /// Publishes pings on the samples service, hears pongs on the commands service.
    Pinger,
    /// Hears pings, answers pongs.
    Peer,
}

/// One end's ports of the ping-pong, on the deployment's samples and commands services (as
/// [`BenchPing`]s) and its two events. Fields drop in order: ports, then services, then the node.
struct BenchPorts {
    publ: Pub<BenchPing>,
    sub: Sub<BenchPing>,
    notifier: iceoryx2::port::notifier::Notifier<ipc::Service>,
    listener: iceoryx2::port::listener::Listener<ipc::Service>,
    ping: PubSub<BenchPing>,
    pong: PubSub<BenchPing>,
    _events: (Event, Event),
    _node: Node<ipc::Service>,
}

impl BenchPorts {
    fn open(dep: &str, side: Side) -> Result<Self> {
        use protocol::streams::{COMMANDS, SAMPLES};
        let name = if side == Side::Peer {
            "bench-peer"
        } else {
            "bench"
        };
        let node = deployment::node(dep, name)?;
        let ping = deployment::pubsub_on::<BenchPing>(&node, dep, &SAMPLES)?;
        let pong = deployment::pubsub_on::<BenchPing>(&node, dep, &COMMANDS)?;
        let sample_ready = deployment::event(&node, dep, Role::SampleReady)?;
        let command_ready = deployment::event(&node, dep, Role::CommandReady)?;
        let (out, inn, ev_out, ev_in) = match side {
            Side::Pinger => (&ping, &pong, &sample_ready, &command_ready),
            Side::Peer => (&pong, &ping, &command_ready, &sample_ready),
        };
        let e = |e: &dyn std::fmt::Debug| anyhow!("{e:?}");
        Ok(Self {
            publ: out.publisher_builder().create().map_err(|x| e(&x))?,
            sub: inn.subscriber_builder().create().map_err(|x| e(&x))?,
            notifier: ev_out.notifier_builder().create().map_err(|x| e(&x))?,
            listener: ev_in.listener_builder().create().map_err(|x| e(&x))?,
            ping,
            pong,
            _events: (sample_ready, command_ready),
            _node: node,
        })
    }
}

/// The peer of the ping-pong (a separate process): echoes every ping.
pub fn peer(mode: &str, dep: &str, sock: Option<PathBuf>, cycles: u64) -> Result<()> {
    let _ = rt::apply(&RtConfig {
        fifo_priority: Some(70),
        timer_slack_ns: Some(1),
        ..Default::default()
    });
    match mode {
        "uds" => {
            let (me, them) = socks(&sock.ok_or_else(|| anyhow!("--sock needed"))?);
            let s = UnixDatagram::bind(&them)?;
            s.set_read_timeout(Some(Duration::from_secs(5)))?;
            let mut buf = [0u8; 64];
            for _ in 0..cycles {
                let n = s.recv(&mut buf)?;
                s.send_to(&buf[..n], &me)?;
            }
            Ok(())
        }
        "iox-poll" | "iox-event" => {
            let ports = BenchPorts::open(dep, Side::Peer)?;
            let BenchPorts {
                publ,
                sub,
                notifier,
                listener,
                ..
            } = &ports;
            let until = rt::now_ns() + cycles * PERIOD_NS + 10_000_000_000;
            let mut done = 0;
            while done < cycles && rt::now_ns() < until {
                if let Ok(Some(p)) = sub.receive() {
                    let _ = publ.send_copy(*p);
                    let _ = notifier.notify();
                    done += 1;
                    continue;
                }
                if mode == "iox-event" {
                    // SAFETY: the listener owns the descriptor and outlives this call.
                    let fd = unsafe { listener.file_descriptor().native_handle() };
                    if rt::wait_readable_until(fd, rt::now_ns() + PERIOD_NS) == rt::Woke::Readable {
                        let _ = listener.try_wait(|_| {});
                    }
                } else {
                    std::hint::spin_loop();
                }
            }
            Ok(())
        }
        _ => bail!("unknown mode {mode}"),
    }
}

fn socks(base: &Path) -> (PathBuf, PathBuf) {
    (base.with_extension("a"), base.with_extension("b"))
}

/// Runs one ping-pong: this process pings at 1 ms absolute ticks, records round trips.
pub(super) fn ping_pong(mode: &str, cycles: u64) -> Result<Histogram<u64>> {
    let exe = std::env::current_exe()?;
    let mut h = hist();
    let _ = rt::apply(&RtConfig {
        fifo_priority: Some(80),
        timer_slack_ns: Some(1),
        ..Default::default()
    });
    let res = match mode {
        "uds" => uds_ping_pong(&exe, cycles, &mut h),
        _ => iox_ping_pong(&exe, mode, cycles, &mut h),
    };
    // Back to SCHED_OTHER for the rest of the run.
    rt::back_to_sched_other();
    res.map(|()| h)
}

/// The Unix-datagram ping-pong with a `bench-peer` child, one round trip a period into `h`.
fn uds_ping_pong(exe: &std::path::Path, cycles: u64, h: &mut Histogram<u64>) -> Result<()> {
    let mode = "uds";
    let sock = std::env::temp_dir().join(format!("ramp-bench-{}", std::process::id()));
    let (me, them) = socks(&sock);
    let _ = std::fs::remove_file(&me);
    let _ = std::fs::remove_file(&them);
    let s = UnixDatagram::bind(&me)?;
    s.set_read_timeout(Some(Duration::from_millis(500)))?;
    let mut child = std::process::Command::new(exe)
        .args([
            "bench-peer",
            "--mode",
            mode,
            "--cycles",
            &cycles.to_string(),
            "--sock",
        ])
        .arg(&sock)
        .spawn()?;
    let t_wait = rt::now_ns() + 5_000_000_000;
    while !them.exists() && rt::now_ns() < t_wait {
        std::thread::sleep(Duration::from_millis(5));
    }
    let t0 = rt::now_ns() + 5_000_000;
    let mut buf = [0u8; 64];
    for k in 0..cycles {
        let t = t0 + k * PERIOD_NS;
        rt::sleep_until_ns(t);
        s.send_to(&[7u8; 64], &them)?;
        if s.recv(&mut buf).is_ok() {
            let _ = h.record(rt::now_ns().saturating_sub(t).max(1));
        }
    }
    let _ = child.wait();
    let _ = std::fs::remove_file(&me);
    let _ = std::fs::remove_file(&them);
    Ok(())
}

/// The iceoryx2 ping-pong with a `bench-peer` child (`iox-event`: the wait on an event;
/// otherwise busy-polling), one round trip a period into `h`.
fn iox_ping_pong(
    exe: &std::path::Path,
    mode: &str,
    cycles: u64,
    h: &mut Histogram<u64>,
) -> Result<()> {
    let dep = format!("bench{}", std::process::id());
    let ports = BenchPorts::open(&dep, Side::Pinger)?;
    let BenchPorts {
        publ,
        sub,
        notifier,
        listener,
        ..
    } = &ports;
    let mut child = std::process::Command::new(exe)
        .args([
            "bench-peer",
            "--mode",
            mode,
            "--cycles",
            &cycles.to_string(),
            "--deployment",
            &dep,
        ])
        .spawn()?;
    let t_wait = rt::now_ns() + 5_000_000_000;
    while (ports.ping.dynamic_config().number_of_subscribers() < 1
        || ports.pong.dynamic_config().number_of_publishers() < 1)
        && rt::now_ns() < t_wait
    {
        std::thread::sleep(Duration::from_millis(5));
    }
    std::thread::sleep(Duration::from_millis(50));
    let t0 = rt::now_ns() + 5_000_000;
    for k in 0..cycles {
        let t = t0 + k * PERIOD_NS;
        rt::sleep_until_ns(t);
        let _ = publ.send_copy(BenchPing {
            seq: k,
            t_ns: t,
            pad: [0; 6],
        });
        let _ = notifier.notify();
        let deadline = t + 500_000_000;
        loop {
            if let Ok(Some(p)) = sub.receive() {
                if p.seq == k {
                    let _ = h.record(rt::now_ns().saturating_sub(t).max(1));
                    break;
                }
                continue;
            }
            let now = rt::now_ns();
            if now > deadline {
                break;
            }
            if mode == "iox-event" {
                // High-resolution bounded wait (never iceoryx2's tick-rounded timed_wait).
                // SAFETY: the listener owns the descriptor and outlives this call.
                let fd = unsafe { listener.file_descriptor().native_handle() };
                if rt::wait_readable_until(fd, deadline) == rt::Woke::Readable {
                    let _ = listener.try_wait(|_| {});
                }
            } else {
                std::hint::spin_loop();
            }
        }
    }
    let _ = child.wait();
    drop(ports);
    let _ = deployment::remove_if_idle(&dep);
    Ok(())
}

pub(super) fn timer_floor(cycles: u64) -> Histogram<u64> {
    let mut h = hist();
    let _ = rt::apply(&RtConfig {
        fifo_priority: Some(80),
        timer_slack_ns: Some(1),
        ..Default::default()
    });
    rt::timer_floor(PERIOD_NS, |k, lat| {
        let _ = h.record(lat.max(1));
        k + 1 < cycles
    });
    rt::back_to_sched_other();
    h
}
