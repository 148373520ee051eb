//! the monitor's memory does not grow with the run. Three million synthetic cycles
//! (50 minutes at 1 kHz, 7 joints, with misses, a stall without telemetry and parameter changes)
//! through exactly what `monitor run` / `monitor attach` keep per cycle: the join, the timing
//! histograms, the event log, the row sink (tracking accumulator, plot envelope, streamed
//! signals.csv) and the streaming recorder. A global allocator counts the live heap bytes.
//!
//! What may grow is the one compressed histogram per metric and second of the interval logs
//! (a few hundred bytes each): the test measures the heap's growth over the run and asserts that
//! the interval logs account for it: at most 1.5 × their growth (their vectors' spare capacity)
//! plus 512 KB (the recording's chunk index); a leak of one byte a cycle, 2.5 MB over the
//! measured 2500 s, fails it. And it stays under 8 MB an hour. The signals.csv writer's
//! batches are counted apart: how many there are depends on how far its thread lagged.

use monitor::events::EventLog;
use monitor::live::join::CycleJoiner;
use monitor::recording::Recorder;
use monitor::schema::Wire;
use monitor::signals;
use monitor::signals::{CsvThread, LIVE_CSV_BATCH};
use monitor::sink::RowSink;
use monitor::timing::Timing;
use protocol::{flags, Command, Sample, Telemetry, Truth};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicIsize, Ordering};

struct Live;
static LIVE: AtomicIsize = AtomicIsize::new(0);

unsafe impl GlobalAlloc for Live {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        LIVE.fetch_add(l.size() as isize, Ordering::Relaxed);
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        LIVE.fetch_sub(l.size() as isize, Ordering::Relaxed);
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, new: usize) -> *mut u8 {
        LIVE.fetch_add(new as isize - l.size() as isize, Ordering::Relaxed);
        unsafe { System.realloc(p, l, new) }
    }
}

#[global_allocator]
static GLOBAL: Live = Live;

const N: u32 = 7;

fn cycle(k: u64) -> (Sample, Command, Option<Telemetry>, Truth) {
    let t_k = 1_000_000_000 + k * 1_000_000;
    let x = k as f64 * 1e-3;
    let mut s = Sample {
        k,
        t_k_ns: t_k,
        publish_ns: t_k + 30_000,
        n: N,
        ..Sample::default()
    };
    for j in 0..N as usize {
        s.q[j] = (x + j as f64).sin();
        s.tau[j] = (2.0 * x).cos();
    }
    let mut c = Command {
        k,
        n: N,
        send_ns: t_k + 90_000,
        ..Command::default()
    };
    c.tau[..N as usize].copy_from_slice(&s.tau[..N as usize]);
    // a 2 s stall of the controller every 10 minutes: no telemetry
    let stalled = (600_000..602_000).contains(&(k % 1_200_000));
    let tel = (!stalled).then(|| {
        let mut t = Telemetry {
            k,
            t_k_ns: t_k,
            recv_ns: t_k + 40_000,
            cycle_ns: 50_000,
            n: N,
            ..Telemetry::default()
        };
        for j in 0..N as usize {
            t.q_ref[j] = s.q[j] - 1e-3;
            t.m_bar[j * protocol::MAX_JOINTS + j] = 1.0;
        }
        t
    });
    let missed = k.is_multiple_of(997) || stalled;
    let mut g = Truth {
        k,
        t_k_ns: t_k,
        wake_ns: t_k + 20_000 + (k % 13) * 1000,
        cmd_arrival_ns: if missed { 0 } else { t_k + 95_000 },
        epoch: k / 700_000, // a parameter change every 700 s
        n: N,
        flags: if missed { flags::MISSED } else { 0 }
            | if stalled { flags::SAFE_TORQUE } else { 0 },
        ..Truth::default()
    };
    g.q[..N as usize].copy_from_slice(&s.q[..N as usize]);
    for j in 0..N as usize {
        g.m[j * protocol::MAX_JOINTS + j] = 1.0 + 0.1 * g.epoch as f64;
    }
    (s, c, tel, g)
}

/// What the monitor's attach loop does with each joined cycle.
fn take(
    cy: monitor::live::join::Cycle,
    timing: &mut Timing,
    events: &mut EventLog,
    sink: &mut RowSink,
    csv: &mut CsvThread,
) {
    timing.add_cycle(
        &cy.truth,
        cy.telemetry.as_ref(),
        cy.command.map(|x| x.send_ns),
    );
    let t = timing.t_of(cy.truth.t_k_ns, cy.truth.k);
    events.see(&cy, t);
    let row = signals::row_of(&cy, t);
    sink.push(&row, events);
    csv.push(row);
}

#[test]
fn three_million_cycles_leave_the_monitors_memory_flat() {
    let dir = std::env::temp_dir().join(format!("ramp-mem-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut joiner = CycleJoiner::default();
    let mut timing = Timing::default();
    let mut events = EventLog::default();
    let mut sink = RowSink::new(0.5);
    // signals.csv as the live monitor writes it (to /dev/null: the memory, not the disk)
    let mut csv = CsvThread::start(std::path::Path::new("/dev/null"), LIVE_CSV_BATCH).unwrap();
    let mut rec = Recorder::create(&dir.join("r.mcap"), 0, Some(("s.toml", "x = 1"))).unwrap();
    let total: u64 = 3_000_000;
    let mut live_at = Vec::new();
    let started = std::time::Instant::now();
    for k in 0..total {
        let (s, c, tel, g) = cycle(k);
        joiner.push_sample(&s);
        joiner.push_command(&c);
        rec.put(&Wire::Sample(s)).unwrap();
        rec.put(&Wire::Command(c)).unwrap();
        if let Some(t) = &tel {
            joiner.push_telemetry(t);
            rec.put(&Wire::Telemetry(*t)).unwrap();
        }
        joiner.push_truth(&g);
        rec.put(&Wire::Truth(g)).unwrap();
        while let Some(cy) = joiner.pop() {
            take(cy, &mut timing, &mut events, &mut sink, &mut csv);
        }
        if k.is_multiple_of(500_000) || k + 1 == total {
            // the heap less the signals.csv writer's batches, whose count depends on how far
            // its thread lagged at some point (bounded, recycled: BENCHMARKS.md)
            let held: usize = timing.metrics.iter().map(|m| m.interval_bytes()).sum();
            let live = LIVE.load(Ordering::Relaxed) - csv.batch_bytes() as isize;
            live_at.push((k, live, held));
        }
    }
    for cy in joiner.flush() {
        take(cy, &mut timing, &mut events, &mut sink, &mut csv);
    }
    let summary = sink.acc.finish();
    let interval_bytes: usize = timing.metrics.iter().map(|m| m.interval_bytes()).sum();
    eprintln!("live heap bytes at k: {live_at:?}; interval logs hold {interval_bytes} bytes");
    // everything went through
    assert_eq!(timing.cycles, total);
    assert_eq!(sink.rows, total);
    assert_eq!(csv.finish().unwrap(), total);
    assert_eq!(events.changes.len(), 4, "a change every 700 s");
    assert_eq!(summary.changes.len(), 4);
    assert!(sink.env.rows().len() <= 4 * 1000 + 2);
    assert!(!events.safe_torque.is_empty());
    // Growth from the first minute-equivalent (k = 500 000 is 8 min in) to the end (50 min):
    let (first, first_logs) = (live_at[1].1, live_at[1].2);
    let (last, last_logs) = (live_at.last().unwrap().1, live_at.last().unwrap().2);
    let per_hour = (last - first) as f64 / ((total - live_at[1].0) as f64 / 3_600_000.0);
    eprintln!(
        "growth {:.2} MB over {:.0} s: {:.2} MB per hour",
        (last - first) as f64 / 1e6,
        (total - live_at[1].0) as f64 / 1e3,
        per_hour / 1e6
    );
    // what grew is the interval logs' compressed seconds, not rows or anything per cycle
    let grown = (last - first) as f64;
    let logs = (last_logs - first_logs) as f64;
    eprintln!("of which the interval logs {:.2} MB", logs / 1e6);
    assert!(
        grown <= 1.5 * logs + 524_288.0,
        "the heap grew by {grown} bytes, the interval logs by {logs}: something else grows"
    );
    assert!(
        per_hour < 8e6,
        "the monitor grows by {:.1} MB per hour",
        per_hour / 1e6
    );
    assert!(interval_bytes == last_logs && interval_bytes < 8_000_000);
    rec.finish().unwrap();
    // Written without falling behind: the 50 minutes of cycles, recorded to a real file with
    // the rest of what a live monitor does per cycle, at least 20 times faster than they come
    // (about 150 times here, beside stress-ng --cpu 2 too; docs/realtime.md lists the bound).
    let took = started.elapsed().as_secs_f64();
    let size = std::fs::metadata(dir.join("r.mcap")).unwrap().len() as f64 / 1e6;
    eprintln!(
        "{total} cycles through the monitor's per-cycle work and a {size:.0} MB recording in {took:.1} s: {:.0}x real time",
        total as f64 / 1000.0 / took
    );
    assert!(size > 100.0, "the recording holds {size} MB");
    assert!(
        took < total as f64 / 1000.0 / 20.0,
        "{took} s for {} s of cycles: under 20x real time",
        total / 1000
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
