//! The lockstep that follows a live run ([`lockstep::run_as`], `monitor sim --as-run`): from a
//! recording of a run without misses it is the plain lockstep, row for row; from one whose
//! plant missed commands and whose controller skipped samples, it misses and skips exactly
//! there. (`tests/tests/e2e.rs`, `faults.rs` and `settings.rs` compare it with live runs.)

use monitor::cycle::Cycle;
use monitor::recording::tap::{Pace, Tap};
use monitor::recording::Recorder;
use monitor::schema::Wire;
use monitor::signals::SignalRow;
use monitor::study::replay::AsRun;
use monitor::{scenario, study::lockstep};
use protocol::flags;
use std::path::{Path, PathBuf};

fn file(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .join("scenarios")
        .join(format!("{name}.toml"))
}

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("as-run-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Records the plain lockstep of `p` as a live monitor records a run, with `edit` applied to
/// each cycle first (None: the cycle is recorded as it is).
fn record(p: &scenario::Prepared, path: &Path, edit: &dyn Fn(&mut Cycle)) -> Vec<SignalRow> {
    let rec = Recorder::create(path, 0, None).unwrap();
    let mut tap = Tap::start(Some(rec), None, 0, Pace::Wait).unwrap();
    let mut rows = Vec::new();
    lockstep::run_streamed(
        p,
        lockstep::NoisePath::Everywhere,
        &mut |c: &Cycle, r: &SignalRow| {
            let mut c = *c;
            edit(&mut c);
            for w in monitor::observer::messages_of(&c) {
                tap.send(w);
            }
            rows.push(*r);
        },
    );
    let rep = tap.finish([]);
    assert_eq!((rep.failed, rep.dropped), (None, 0));
    rows
}

/// Rows equal to the last bit (their NaN padding included, which `==` would call unequal).
fn same(a: &SignalRow, b: &SignalRow) -> bool {
    format!("{a:?}") == format!("{b:?}")
}

fn follow(p: &scenario::Prepared, path: &Path) -> (Vec<Cycle>, Vec<SignalRow>) {
    let live = AsRun::read(path).unwrap();
    let (mut cycles, mut rows) = (Vec::new(), Vec::new());
    lockstep::run_as(p, &live, &mut |c: &Cycle, r: &SignalRow| {
        cycles.push(*c);
        rows.push(*r);
    });
    (cycles, rows)
}

#[test]
fn a_run_without_misses_is_followed_as_the_plain_lockstep_runs_it() {
    let d = dir("plain");
    let p = scenario::prepare(&file("paper-payload-hp30")).unwrap();
    let rec = d.join("r.mcap");
    let plain = record(&p, &rec, &|_| {});
    let (_, followed) = follow(&p, &rec);
    assert_eq!(followed.len(), plain.len());
    assert!(plain.len() >= 8000);
    for (a, b) in followed.iter().zip(&plain) {
        assert!(same(a, b), "at k = {}: {a:?} vs {b:?}", a.k);
    }
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn a_stall_is_followed_where_it_happened_misses_safe_torque_and_skipped_samples() {
    let d = dir("stall");
    let p = scenario::prepare(&file("paper-nominal-noisefree")).unwrap();
    let rec = d.join("r.mcap");
    // as a 40-cycle controller stall records: no command or telemetry for k in 1000..1040,
    // truth flags MISSED there; the controller answers again at 1040
    let stalled = |k: u64| (1000..1040).contains(&k);
    record(&p, &rec, &|c: &mut Cycle| {
        if stalled(c.truth.k) {
            c.command = None;
            c.telemetry = None;
            c.truth.flags |= flags::MISSED;
        }
    });
    let (cycles, rows) = follow(&p, &rec);
    let missed: Vec<u64> = cycles
        .iter()
        .filter(|c| c.truth.flags & flags::MISSED != 0)
        .map(|c| c.truth.k)
        .collect();
    assert_eq!(missed, (1000..1040).collect::<Vec<_>>());
    // the safe torque from the 20th consecutive miss (docs/design.md §1: K = 20)
    let safe: Vec<u64> = cycles
        .iter()
        .filter(|c| c.truth.flags & flags::SAFE_TORQUE != 0)
        .map(|c| c.truth.k)
        .collect();
    assert_eq!(safe, (1019..1040).collect::<Vec<_>>());
    // no answer where the live controller gave none, an answer everywhere else
    for c in &cycles {
        assert_eq!(
            c.command.is_some(),
            !stalled(c.truth.k),
            "k = {}",
            c.truth.k
        );
    }
    // up to the stall it is the plain run; from it on the arm moved otherwise
    let plain = lockstep::run(&p).rows;
    assert!(rows[..1000].iter().zip(&plain).all(|(a, b)| same(a, b)));
    assert!(!same(&rows[1100], &plain[1100]));
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn a_recording_that_cannot_be_followed_from_k_0_is_refused_with_the_reason() {
    let d = dir("gap");
    for (name, ks) in [("late", vec![5u64, 6, 7]), ("gap", vec![0, 1, 3])] {
        let path = d.join(format!("{name}.mcap"));
        let mut rec = Recorder::create(&path, 0, None).unwrap();
        for k in ks {
            let t = protocol::Truth {
                k,
                n: 2,
                ..protocol::Truth::default()
            };
            rec.put(&Wire::Truth(t)).unwrap();
        }
        rec.finish().unwrap();
        let e = AsRun::read(&path).err().expect("refused").to_string();
        assert!(
            e.contains("cannot be followed from k = 0") && e.contains("truth k = "),
            "{name}: {e}"
        );
    }
    std::fs::remove_dir_all(&d).unwrap();
}
