//! The tools robotics engineers look with: a plain Foxglove WebSocket client (Python
//! `websockets` + `protobuf`, nothing of this project) on `monitor run --foxglove`, Python's
//! `mcap` + `mcap-protobuf-support` on recording.mcap, a viewer that stops reading, and replay of
//! a long recording in constant memory.
//!
//! The clients need the venv (`clients/python/setup.sh`, which `.ci/run` runs); without it these
//! tests fail with that instruction, they never pass unchecked.

use e2e::*;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

const SECS: fn(u64) -> Duration = Duration::from_secs;

/// A port nobody listens on now (bound and released: the monitor binds it right after).
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn script(name: &str) -> PathBuf {
    repo_root().join("clients/python").join(name)
}

fn run_with_view(scen: &Path, out: &Path, port: u16) -> Guarded {
    Guarded::spawn(
        "monitor run --foxglove",
        Command::new(bin("monitor"))
            .args([
                "run",
                "--no-plots",
                "--foxglove",
                &format!("127.0.0.1:{port}"),
            ])
            .arg(scen)
            .arg("--out")
            .arg(out)
            .env("RAMP_PLAIN", "1")
            .stdout(Stdio::null())
            .stderr(Stdio::piped()),
        SECS(120),
    )
}

fn viewer(port: u16, seconds: f64, out: &Path, stall: bool) -> Guarded {
    let mut c = Command::new(venv_python());
    c.arg(script("foxglove_view.py"))
        .args(["--url", &format!("ws://127.0.0.1:{port}")])
        .args(["--seconds", &seconds.to_string(), "--wait", "60"])
        .arg("--out")
        .arg(out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    if stall {
        c.arg("--stall");
    }
    Guarded::spawn("foxglove_view.py", &mut c, SECS(120))
}

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_str(
        &std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display())),
    )
    .unwrap()
}

/// [[k, q1, q2, ...], ...] as (k, q).
fn kq(v: &serde_json::Value) -> Vec<(u64, Vec<f64>)> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|r| {
            let r = r.as_array().unwrap();
            (
                r[0].as_u64().unwrap(),
                r[1..].iter().map(|x| x.as_f64().unwrap()).collect(),
            )
        })
        .collect()
}

/// The monitor's own sequence check of the plant's two streams, which carry every cycle:
/// (stream, received, lost). (Commands and telemetry have gaps of their own wherever the
/// controller answered only the newest of a backlog; replay's "answered = compared" is their
/// check.)
fn monitor_losses(out: &Path) -> Vec<(String, u64, u64)> {
    summary(out)["sequence"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| {
            (
                e[0].as_str().unwrap().to_string(),
                e[1]["received"].as_u64().unwrap(),
                e[1]["lost"].as_u64().unwrap(),
            )
        })
        .filter(|(s, _, _)| s == "samples" || s == "truth")
        .collect()
}

/// `monitor replay DIR`'s stdout; fails unless it exits 0.
fn replay_ok(dir: &Path, limit: Duration) -> String {
    let r = run(
        "monitor replay",
        Command::new(bin("monitor")).arg("replay").arg(dir),
        limit,
    );
    let text = String::from_utf8_lossy(&r.stdout).to_string();
    assert!(
        r.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&r.stderr)
    );
    text
}

/// A truth value carried as f32 equals the CSV's f64 (printed to 9 decimals) within f32
/// rounding: half an ulp of f32 is |x|·2⁻²⁴, the CSV's rounding 5e-10.
fn f32_equal(got: f64, csv: f64) -> bool {
    (got - csv).abs() <= csv.abs() * f32::EPSILON as f64 + 1e-9
}

/// One run with a live viewer for 3 s: its directory, the run's output and the viewer's JSON;
/// Err if the port [`free_port`] found was taken before the monitor bound it (another process's
/// bind or outgoing connection in between: a loaded repeat round once hit it).
fn fox_try(i: usize) -> Result<(PathBuf, PathBuf, serde_json::Value), String> {
    let dir = tmp(&format!("fox{i}"));
    let dep = deployment(&format!("fox{i}"));
    let scen = plain_scenario(&dir, "fox", &dep, 6.0, "");
    let out = dir.join("run");
    let port = free_port();
    let view = dir.join("view.json");
    // The viewer first: it waits for the server, which is up before the loop starts.
    let mut v = viewer(port, 3.0, &view, false);
    let m = run_with_view(&scen, &out, port).wait();
    let err = String::from_utf8_lossy(&m.stderr);
    if !m.status.success() && err.contains("Address already in use") {
        drop(v);
        return Err(format!("port {port} taken before the monitor bound it"));
    }
    assert!(m.status.success(), "monitor run: {err}");
    let vo = v.wait();
    assert!(
        vo.status.success(),
        "foxglove_view.py: {}{}",
        String::from_utf8_lossy(&vo.stdout),
        String::from_utf8_lossy(&vo.stderr)
    );
    let j = json(&view);
    Ok((dir, out, j))
}

/// Why the viewer's streams fall short of 90 % of the cycles each spanned, if one does.
fn coverage_shortfall(j: &serde_json::Value) -> Option<String> {
    ["samples", "truth", "commands", "telemetry"]
        .iter()
        .find_map(|stream| {
            let got = kq(&j[*stream]);
            let (first, last) = (got.first()?.0, got.last()?.0);
            let span = last.saturating_sub(first) + 1;
            ((got.len() as f64) < 0.9 * span as f64).then(|| {
                format!(
                    "{stream}: {} of the {span} cycles k = {first}..{last}",
                    got.len()
                )
            })
        })
}

#[test]
fn a_live_foxglove_client_and_python_mcap_see_what_signals_csv_holds() {
    let _rt = rt_exclusive();
    // A viewer that falls behind has its oldest messages dropped by the server (by design: a
    // slow viewer costs the loop nothing), and a loaded host can slow the Python client that
    // much (a clean-clone CI run: 2061 of 2991 commands). Such a try is inconclusive, as is one
    // whose free port was taken before the monitor bound it; five of them fail the test.
    let mut tries = Vec::new();
    let (dir, out, j) = loop {
        let shortfall = match fox_try(tries.len()) {
            Ok((dir, out, j)) => match coverage_shortfall(&j) {
                None => break (dir, out, j),
                Some(why) => why,
            },
            Err(why) => why,
        };
        if tries.len() == 4 {
            panic!("five tries inconclusive: {tries:?}, then {shortfall}");
        }
        eprintln!("try {}: inconclusive ({shortfall}); again", tries.len() + 1);
        tries.push(shortfall);
    };

    // Every channel advertised with its protobuf schema, under the recording's names.
    let mut topics: Vec<(String, String, String, String)> = j["advertised"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| {
            let s = |k: &str| a[k].as_str().unwrap_or("").to_string();
            (
                s("topic"),
                s("encoding"),
                s("schemaName"),
                s("schemaEncoding"),
            )
        })
        .collect();
    topics.sort();
    let mut want: Vec<(String, String, String, String)> = monitor::schema::TOPICS
        .iter()
        .zip(monitor::schema::SCHEMAS)
        .map(|(t, s)| {
            (
                t.to_string(),
                "protobuf".into(),
                s.to_string(),
                "protobuf".into(),
            )
        })
        .collect();
    want.sort();
    assert_eq!(topics, want);
    assert_eq!(j["decode_errors"].as_u64(), Some(0), "{}", j["counts"]);

    // Over its 3 s, in k order on every stream (and, from the loop above, at least 90 % of the
    // cycles it spanned).
    let rows = signal_rows(&out);
    for stream in ["samples", "truth", "commands", "telemetry"] {
        let got = kq(&j[stream]);
        assert!(!got.is_empty(), "no {stream} received");
        let (first, last) = (got[0].0, got[got.len() - 1].0);
        assert!(
            got.windows(2).all(|w| w[0].0 < w[1].0),
            "{stream} not in k order"
        );
        assert!(
            last - first + 1 >= 1500,
            "{stream}: k {first}..{last} in 3 s"
        );
    }
    // Truth's q is the true q signals.csv holds (q1.. in columns 1..), to f32.
    let truth = kq(&j["truth"]);
    for (k, q) in &truth {
        for (i, x) in q.iter().enumerate() {
            let csv: f64 = rows[*k as usize][1 + i].parse().unwrap();
            assert!(f32_equal(*x, csv), "k = {k} q{}: live {x} csv {csv}", i + 1);
        }
    }

    // Telemetry's q_ref is what signals.csv holds (f32 on the wire), and a command's torque is
    // the one the plant applied from its k on (row k's truth; this run saturates nothing).
    let qref = e2e::signal_col(&out, "q1_ref");
    for (k, q) in &kq(&j["telemetry"]) {
        for (i, x) in q.iter().enumerate() {
            let csv: f64 = rows[*k as usize][qref + i].parse().unwrap();
            assert!(
                f32_equal(*x, csv),
                "k = {k} q{}_ref: live {x} csv {csv}",
                i + 1
            );
        }
    }
    let (tau, fl) = (
        e2e::signal_col(&out, "tau1"),
        e2e::signal_col(&out, "flags"),
    );
    let mut compared = 0;
    for (k, t) in &kq(&j["commands"]) {
        let row = &rows[*k as usize];
        // a command that came late is not the one applied
        if row[fl].parse::<u32>().unwrap() & protocol::flags::MISSED != 0 {
            continue;
        }
        for (i, x) in t.iter().enumerate() {
            let csv: f64 = row[tau + i].parse().unwrap();
            // signals.csv prints τ to 6 decimals
            assert!(
                (x - csv).abs() <= 5e-7 + 1e-12 * x.abs(),
                "command k = {k} tau{}: live {x}, applied {csv}",
                i + 1
            );
        }
        compared += 1;
    }
    assert!(compared > 1000, "{compared} commands compared");

    // The recording, read by Python's mcap + mcap-protobuf-support: one sample and one truth per
    // cycle in k order, truth's q = signals.csv, and the live samples are its samples, bit for bit.
    let dump = dir.join("rec.json");
    let r = run(
        "read_recording.py",
        Command::new(venv_python())
            .arg(script("read_recording.py"))
            .arg(out.join("recording.mcap"))
            .arg("--dump")
            .arg(&dump),
        SECS(120),
    );
    assert!(
        r.status.success(),
        "read_recording.py: {}",
        String::from_utf8_lossy(&r.stderr)
    );
    let d = json(&dump);
    // (Python's reader lists the channels that carry messages: this run changes no parameter.)
    for t in &monitor::schema::TOPICS[..4] {
        assert_eq!(d["channels"][t][1], "protobuf", "{t}: {}", d["channels"]);
        assert_eq!(d["channels"][t][2], "protobuf", "{t}");
    }
    let cycles = rows.len() as u64;
    assert_eq!(cycles, 6000);
    let rec_samples = kq(&d["samples"]);
    let rec_truth = kq(&d["truth"]);
    assert!(
        rec_samples.iter().map(|s| s.0).eq(0..cycles),
        "recorded samples are not one per cycle in k order"
    );
    assert!(
        rec_truth.iter().map(|s| s.0).eq(0..cycles),
        "recorded truth is not one per cycle in k order"
    );
    for (k, q) in &rec_truth {
        for (i, x) in q.iter().enumerate() {
            let csv: f64 = rows[*k as usize][1 + i].parse().unwrap();
            assert!(
                f32_equal(*x, csv),
                "recorded k = {k} q{}: {x} csv {csv}",
                i + 1
            );
        }
    }
    let live_samples = kq(&j["samples"]);
    for (k, q) in &live_samples {
        let rq = &rec_samples[*k as usize].1;
        assert!(
            q.iter().zip(rq).all(|(a, b)| a.to_bits() == b.to_bits()),
            "k = {k}: live sample q {q:?}, recorded {rq:?}"
        );
    }
    // The monitor itself lost nothing while it served.
    for (s, received, lost) in monitor_losses(&out) {
        assert_eq!(
            lost, 0,
            "{s}: the monitor lost {lost} ({received} received)"
        );
    }
    assert!(
        std::fs::read_to_string(out.join("report.txt"))
            .unwrap()
            .contains("live view"),
        "the report has no live view line"
    );
}

#[test]
fn a_viewer_that_stops_reading_costs_the_run_nothing() {
    // A client that subscribes to everything and then never reads: the server's queue for it
    // fills and drops (the SDK's per-client backlog). What such a viewer could break is on the
    // monitor's side, since the loop is in other processes: the join (messages lost by the
    // monitor) and the recording. Both must be whole. The loop's own misses are printed, not
    // asserted: on this machine they vary from run to run by hundreds with no viewer at all.
    let _rt = rt_exclusive();
    let dir = tmp("foxstall");
    let dep = deployment("foxstall");
    let scen = plain_scenario(&dir, "foxstall", &dep, 6.0, "");
    let out = dir.join("run");
    let port = free_port();
    let mut v = viewer(port, 8.0, &dir.join("view.json"), true);
    let m = run_with_view(&scen, &out, port).wait();
    let err = String::from_utf8_lossy(&m.stderr);
    assert!(m.status.success(), "monitor run: {err}");
    let vo = v.wait();
    assert!(
        vo.status.success(),
        "foxglove_view.py --stall: {}",
        String::from_utf8_lossy(&vo.stderr)
    );
    for (s, received, lost) in monitor_losses(&out) {
        assert_eq!(
            lost, 0,
            "{s}: the monitor lost {lost} ({received} received)"
        );
    }
    let sum = summary(&out);
    eprintln!("misses with a stalled viewer: {}", sum["deadline_misses"]);
    assert!(
        !sum["deadline_misses"].is_null(),
        "no deadline_misses in summary.json"
    );
    let report = std::fs::read_to_string(out.join("report.txt")).unwrap();
    assert!(
        !report.contains("NOT recorded") && !report.contains("FAILED"),
        "{report}"
    );
    // The recording is whole: replay compares every answered cycle and finds it identical.
    let text = replay_ok(&out, SECS(60));
    assert!(text.contains("identical"), "{text}");
    assert!(text.contains("replay: 6000 samples"), "{text}");
    // Every command the controller sent is in the recording: as many compared as answered.
    let num = |what: &str| -> u64 {
        let i = text
            .find(what)
            .unwrap_or_else(|| panic!("no {what:?} in {text}"));
        text[..i]
            .split_whitespace()
            .last()
            .unwrap()
            .parse()
            .unwrap()
    };
    assert_eq!(num(" answered cycles"), num(" commands compared"), "{text}");
}

#[test]
fn a_port_already_served_is_refused_before_the_loop_starts() {
    // Not beside the live-viewer tests: its bind of port 0 could take the port they found free.
    let _rt = rt_exclusive();
    let dir = tmp("foxbusy");
    let dep = deployment("foxbusy");
    let scen = plain_scenario(&dir, "foxbusy", &dep, 2.0, "");
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = taken.local_addr().unwrap().to_string();
    let o = run(
        "monitor run --foxglove (taken)",
        Command::new(bin("monitor"))
            .args(["run", "--no-plots", "--foxglove", &addr])
            .arg(&scen)
            .arg("--out")
            .arg(dir.join("run"))
            .stdout(Stdio::null())
            .stderr(Stdio::piped()),
        SECS(60),
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains(&addr) && err.contains("cannot serve"), "{err}");
    // Nothing ran: no plant or controller pid file, no samples.
    assert!(!pid_path(&dep, "plant").exists(), "a plant was started");
    assert!(!dir.join("run/signals.csv").exists() || signal_rows(&dir.join("run")).is_empty());
    // And a malformed address is named too.
    let o = run(
        "monitor run --foxglove (malformed)",
        Command::new(bin("monitor"))
            .args(["run", "--no-plots", "--foxglove", "8765"])
            .arg(&scen)
            .stdout(Stdio::null())
            .stderr(Stdio::piped()),
        SECS(60),
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("HOST:PORT"), "{err}");
    drop(taken);
}

/// The MB of the line `WHO: peak memory N MB (VmHWM)` that `monitor sim` and `monitor replay`
/// print; the test fails without it.
fn peak_memory_mb(text: &str, who: &str) -> f64 {
    text.lines()
        .find_map(|l| l.strip_prefix(&format!("{who}: peak memory ")))
        .and_then(|l| l.split_whitespace().next())
        .and_then(|x| x.parse().ok())
        .unwrap_or_else(|| panic!("no {who} peak memory line in {text}"))
}

#[test]
fn a_120_s_recording_replays_identically_in_constant_memory() {
    // The lockstep writes the recording (monitor sim --record: the four streams of every cycle,
    // as a live run records them); replay streams it twice and reports its peak memory. Not
    // beside the live runs of this binary: its seconds of full CPU would starve their viewer.
    let _rt = rt_exclusive();
    let dir = tmp("longrec");
    // The same scenario for 30 s and for 120 s: constant memory is the same peak for both,
    // while the file (and the rows, 1 KB each) grow fourfold.
    let record = |secs: u32| {
        let scen = scenario(
            &dir,
            &format!("long{secs}"),
            &format!(
                "duration_s = {secs}.0\n[plant]\n[plant.noise.q]\nkind = \"hp30\"\n[controller]\n"
            ),
        );
        let out = dir.join(format!("sim{secs}"));
        let s = run(
            "monitor sim --record",
            Command::new(bin("monitor"))
                .args(["sim", "--no-plots", "--record"])
                .arg(&scen)
                .arg("--out")
                .arg(&out),
            SECS(300),
        );
        assert!(s.status.success(), "{}", String::from_utf8_lossy(&s.stderr));
        let sim_mb = peak_memory_mb(&String::from_utf8_lossy(&s.stdout), "sim");
        let text = replay_ok(&out, SECS(300));
        let n = secs * 1000;
        assert!(
            text.contains(&format!("replay: {n} samples"))
                && text.contains(&format!("{n} commands compared, 0 differ")),
            "{text}"
        );
        let mb = peak_memory_mb(&text, "replay");
        let size = std::fs::metadata(out.join("recording.mcap")).unwrap().len() as f64 / 1e6;
        eprintln!(
            "{secs} s: monitor sim --record peak memory {sim_mb:.1} MB; recording {size:.1} MB; replay peak memory {mb:.1} MB"
        );
        (sim_mb, size, mb, out)
    };
    let (sim_short, size_short, replay_short, _) = record(30);
    let (sim_long, size, replay_long, out) = record(120);
    // A replay that held the whole recording, or a lockstep that kept its rows, would grow by
    // the file's growth (and the rows' 90 MB): the figures must be able to tell.
    assert!(
        size - size_short > 10.0,
        "the recordings ({size_short} and {size} MB) are too close to tell"
    );
    assert!(
        replay_long - replay_short < 4.0,
        "replay peaked at {replay_short} MB for {size_short} MB and {replay_long} MB for {size} MB"
    );
    assert!(
        sim_long - sim_short < 4.0,
        "monitor sim peaked at {sim_short} MB for 30 s and {sim_long} MB for 120 s"
    );
    // A recording that is cut short is an error, not "identical".
    let bytes = std::fs::read(out.join("recording.mcap")).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let r = run(
        "monitor replay (cut)",
        Command::new(bin("monitor")).arg("replay").arg(&cut),
        SECS(300),
    );
    assert_eq!(
        r.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&r.stdout)
    );
}
