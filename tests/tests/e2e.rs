//! End-to-end tests: the real binaries, real iceoryx2 shared memory, a real 1 kHz clock.
//! Nothing here asserts wall-clock maxima: misses are counted, never required to be zero.

use e2e::{bin, rt_exclusive, tmp, OutputWithin};
use std::path::Path;
use std::process::Command;

#[test]
fn three_processes_run_a_scenario_with_a_payload_change() {
    let _rt = rt_exclusive();
    let dir = tmp("payload");
    let dep = format!("e2e{}", std::process::id());
    let scen = dir.join("short-payload.toml");
    std::fs::write(
        &scen,
        format!(
            r#"name = "short-payload"
duration_s = 3.0
deployment = "{dep}"
[plant]
[controller]
window_s = 0.1
[[timeline]]
t = 1.0
set = {{ ZZ1R = 8.0 }}
"#
        ),
    )
    .unwrap();
    let out = dir.join("report");
    let o = e2e::run(
        "monitor run",
        Command::new(bin("monitor"))
            .arg("run")
            .arg(&scen)
            .arg("--out")
            .arg(&out),
        std::time::Duration::from_secs(60),
    );
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.success(),
        "monitor run failed:\n{stderr}\n{}",
        String::from_utf8_lossy(&o.stdout)
    );
    for f in [
        "report.txt",
        "summary.json",
        "signals.csv",
        "sensor_to_actuator.hgrm",
        "sensor_to_actuator.hlog",
        "wakeup.hlog",
        "timer_floor.hgrm",
        "estimate_solve.hgrm",
        "controller_cycle.hgrm",
        "tracking_error.png",
        "m_estimate.png",
        "latency_percentiles.png",
        "per_second_max.png",
        "plant.log",
        "controller.log",
    ] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    let s = e2e::summary(&out);
    // Exactly the scenario's 3000 cycles, each a row, in k order.
    let cycles = s["cycles"].as_u64().unwrap();
    assert_eq!(cycles, 3000);
    let rows = e2e::signal_rows(&out);
    let (kc, fc, ec) = (
        e2e::signal_col(&out, "k"),
        e2e::signal_col(&out, "flags"),
        e2e::signal_col(&out, "epoch"),
    );
    let m11c = e2e::signal_col(&out, "m11");
    assert_eq!(rows.len() as u64, cycles);
    assert!(rows.iter().enumerate().all(|(i, r)| r[kc] == i.to_string()));
    // Every cycle either had its command at the plant in time or is a counted miss, and the
    // plant's own count (its log) is the report's.
    let misses = s["deadline_misses"]["count"].as_u64().unwrap();
    let flagged = rows
        .iter()
        .filter(|r| r[fc].parse::<u32>().unwrap() & 1 != 0)
        .count() as u64;
    assert_eq!(
        flagged, misses,
        "MISSED flags in signals.csv = the report's misses"
    );
    let plant_log = std::fs::read_to_string(out.join("plant.log")).unwrap();
    assert!(
        plant_log.contains(&format!(
            "stopped after 3000 cycles: {misses} deadline misses"
        )),
        "{plant_log}"
    );
    // Both children ended by themselves, without an error.
    let ctrl_log = std::fs::read_to_string(out.join("controller.log")).unwrap();
    assert!(
        ctrl_log.contains("controller: the plant stopped"),
        "{ctrl_log}"
    );
    // The change held at the k the plant acknowledged, and the truth shows it there.
    let report = std::fs::read_to_string(out.join("report.txt")).unwrap();
    let acked: u64 = report
        .lines()
        .find_map(|l| l.split("holds from k = ").nth(1))
        .and_then(|r| r.trim().parse().ok())
        .unwrap_or_else(|| panic!("no acknowledgement in the report:\n{report}"));
    let changes = s["parameter_changes"].as_array().unwrap();
    assert_eq!(changes.len(), 1);
    assert_eq!(changes[0][0].as_u64().unwrap(), acked);
    // The launcher's account of its timeline is the report's own section, in summary.json too:
    // the one entry, with the k it was acknowledged at.
    assert_eq!(s["timeline"][0], "timeline as sent by the launcher", "{s}");
    let lines = s["timeline"][1].as_array().unwrap();
    assert_eq!(lines.len(), 1, "{lines:?}");
    assert!(
        lines[0]
            .as_str()
            .unwrap()
            .ends_with(&format!("holds from k = {acked}")),
        "{lines:?}"
    );
    // Sent 4 cycles ahead of t = 1 s: it holds at or after k = 996, and the plant's parameter
    // thread (it looks every 2 ms) hands it to the loop within a few cycles; 250 cycles leave
    // room for a host stall, not for a change that waits for something else.
    assert!(
        (996..1250).contains(&acked) && acked < cycles,
        "acknowledged at k = {acked}"
    );
    let at = acked as usize;
    let m11 = |i: usize| rows[i][m11c].parse::<f64>().unwrap();
    assert!(
        (m11(at) - m11(at - 1) - 4.1).abs() < 0.05,
        "true M11 jumps by 8 − 3.9 at k = {acked}"
    );
    assert_eq!(rows[at - 1][ec], "0");
    assert_eq!(rows[at][ec], "1");
    assert!(rows[..at].iter().all(|r| r[ec] == "0") && rows[at..].iter().all(|r| r[ec] == "1"));

    // The interval log is readable by HdrHistogram tooling: one interval per second of the run.
    let log = std::fs::read(out.join("sensor_to_actuator.hlog")).unwrap();
    let n = hdrhistogram::serialization::interval_log::IntervalLogIterator::new(&log)
        .filter(|e| {
            matches!(
                e,
                Ok(hdrhistogram::serialization::interval_log::LogEntry::Interval(_))
            )
        })
        .count();
    assert_eq!(n, 3, "{n} intervals");

    // Nothing of the run is left behind.
    let left = e2e::leftovers(&dep);
    assert!(left.is_empty(), "left behind: {left:?}");
}

#[test]
fn a_bad_config_is_refused_naming_file_key_and_line() {
    let dir = tmp("badcfg");
    let f = dir.join("bad.toml");
    std::fs::write(
        &f,
        "duration_s = 1.0\n[plant]\nsubsteps = 4\nbogus_key = 1\n[controller]\n",
    )
    .unwrap();
    let o = Command::new(bin("plant"))
        .args(["run", "--config"])
        .arg(&f)
        .output_within(300);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains("bad.toml") && err.contains("bogus_key") && err.contains("line 4"),
        "{err}"
    );
    std::fs::write(
        &f,
        "duration_s = 1.0\n[plant]\nparams = { ZZ1R = -1.0 }\n[controller]\n",
    )
    .unwrap();
    let o = Command::new(bin("monitor"))
        .args(["sim"])
        .arg(&f)
        .output_within(300);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("ZZ1R") && err.contains("inertia"),
        "{err}"
    );
}

#[test]
fn plant_simulate_prints_the_initial_state_then_one_row_per_period() {
    let dir = tmp("simulate");
    let f = dir.join("tau.csv");
    let mut text = String::from("t,tau1,tau2\n");
    for i in 0..100 {
        text.push_str(&format!("{},{},{}\n", i as f64 * 1e-3, 2.0, -0.5));
    }
    std::fs::write(&f, text).unwrap();
    let o = Command::new(bin("plant"))
        .args(["simulate", "--torque"])
        .arg(&f)
        .args(["--q0", "0.1,0.2", "--set", "FC1=0"])
        .output_within(300);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout);
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(lines[0], "t,q1,q2,qd1,qd2");
    assert_eq!(lines.len(), 1 + 101);
    // The initial state exactly: t = 0, q = (0.1, 0.2), q̇ = 0 (parsed, exponent and all).
    let first: Vec<f64> = lines[1].split(',').map(|x| x.parse().unwrap()).collect();
    assert_eq!(first, vec![0.0, 0.1, 0.2, 0.0, 0.0], "{}", lines[1]);
    let last: Vec<f64> = lines[101].split(',').map(|x| x.parse().unwrap()).collect();
    assert!((last[0] - 0.1).abs() < 1e-12 && last[3] > 0.0, "{last:?}");
}

#[test]
fn plant_simulate_integrates_a_urdf_arm_and_takes_negative_initial_states_both_ways() {
    let dir = tmp("simurdf");
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    let f = dir.join("tau7.csv");
    let mut text = String::from("t,tau1,tau2,tau3,tau4,tau5,tau6,tau7\n");
    for i in 0..500 {
        text.push_str(&format!("{},0,0,0,0,0,0,0\n", i as f64 * 1e-3));
    }
    std::fs::write(&f, text).unwrap();
    let model = root.join("models/panda.urdf");
    let q0 = "-0.4,0.2,0,-1.5,0,1.5,0.7";
    let outs: Vec<String> = [vec!["--q0", q0], vec![&format!("--q0={q0}")[..]]]
        .iter()
        .map(|q| {
            let o = Command::new(bin("plant"))
                .args(["simulate", "--torque"])
                .arg(&f)
                .arg("--model")
                .arg(&model)
                .args(q)
                .output_within(60);
            assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
            String::from_utf8_lossy(&o.stdout).into_owned()
        })
        .collect();
    assert_eq!(
        outs[0], outs[1],
        "both spellings of a negative --q0 are the same run"
    );
    let lines: Vec<&str> = outs[0].lines().collect();
    assert_eq!(
        lines[0],
        "t,q1,q2,q3,q4,q5,q6,q7,qd1,qd2,qd3,qd4,qd5,qd6,qd7"
    );
    assert_eq!(lines.len(), 1 + 501);
    let first: Vec<f64> = lines[1].split(',').map(|x| x.parse().unwrap()).collect();
    assert_eq!(first[..8], [0.0, -0.4, 0.2, 0.0, -1.5, 0.0, 1.5, 0.7]);
    // With zero torque the arm falls under gravity: it has moved after 0.5 s.
    let last: Vec<f64> = lines[501].split(',').map(|x| x.parse().unwrap()).collect();
    assert!(
        (last[0] - 0.5).abs() < 1e-12 && (last[2] - 0.2).abs() > 0.01,
        "{last:?}"
    );
    // A torque file for the wrong joint count is refused, naming the expected header.
    let bad = Command::new(bin("plant"))
        .args(["simulate", "--torque"])
        .arg(&f)
        .arg("--model")
        .arg(root.join("models/ur5.urdf"))
        .output_within(300);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("t,tau1,tau2,tau3,tau4,tau5,tau6"));
}

#[test]
fn controller_bode_prints_all_four_families() {
    let o = Command::new(bin("controller"))
        .args(["bode", "--l", "10", "--window", "0.1"])
        .output_within(300);
    assert!(o.status.success());
    let out = String::from_utf8_lossy(&o.stdout);
    let mut lines = out.lines();
    assert_eq!(
        lines.next().unwrap(),
        "freq_hz,sin_db,poly_db,fourier_db,hartley_db"
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 1001);
    // SMF: the peak (near 21–23 Hz, docs/design.md §8) is more than 100 dB above anything past 150 Hz.
    let peak = rows.iter().map(|r| r[1]).fold(f64::NEG_INFINITY, f64::max);
    let f_peak = rows.iter().find(|r| r[1] == peak).unwrap()[0];
    let above = rows
        .iter()
        .filter(|r| r[0] > 150.0)
        .map(|r| r[1])
        .fold(f64::NEG_INFINITY, f64::max);
    assert!((15.0..30.0).contains(&f_peak), "SMF peak at {f_peak} Hz");
    assert!(peak - above > 100.0, "SMF attenuation {}", peak - above);
}

#[test]
fn a_monitor_killed_with_sigkill_costs_the_loop_nothing_and_a_new_one_picks_it_up() {
    let _rt = rt_exclusive();
    // A witness monitor watches the whole run, so every miss run is known with its k. A run
    // longer than 5 cycles near the kill or the second attach cannot tell what they cost from
    // what the host did, nor can a witness that began after the loop: that run is tried again,
    // at most eight times, and never passed. (Eight: this kind of host has spells of stalls of
    // 10 ms and more several times a second, measured with cyclictest, and a spell can cover
    // three 4 s runs in a row; a clean-clone CI run had 525, 1297 and 2824 misses in its three,
    // with a miss run of over 5 cycles every 20 to 50 cycles in the third.)
    e2e::until_conclusive(8, kill_a_monitor_once);
}

fn kill_a_monitor_once(attempt: u32) -> Result<(), String> {
    use std::time::Duration;
    let dir = tmp(&format!("sigkill{attempt}"));
    let dep = format!("kill{}x{attempt}", std::process::id());
    let scen = e2e::plain_scenario(&dir, "k", &dep, 4.0, "");
    let mut plant = e2e::spawn_plant(&scen, &["--wait-controller", "10"], Duration::from_secs(40));
    // Readiness, not sleeps. The witness has opened its ports (the deployment's third node,
    // after plant and plant-params) before the controller starts the loop, so it sees every
    // cycle; then the first monitor (the fifth node, after the controller), which is killed
    // while it reads, half a second after it attached.
    let mut witness = e2e::spawn_attach(&dep, &dir.join("w"), Duration::from_secs(40));
    e2e::wait_for_nodes(&dep, 3, Duration::from_secs(20), &mut witness);
    let mut ctrl = e2e::spawn_controller(&scen, Duration::from_secs(40));
    e2e::wait_for_k(&dep, 500, Duration::from_secs(20));
    let mut first = e2e::spawn_attach(&dep, &dir.join("a1"), Duration::from_secs(40));
    e2e::wait_for_nodes(&dep, 5, Duration::from_secs(20), &mut first);
    let k_at_attach = e2e::wait_for_k(&dep, 0, Duration::from_secs(20));
    let k_kill = e2e::wait_for_k(&dep, k_at_attach + 500, Duration::from_secs(20));
    first.signal(libc::SIGKILL);
    let f = first.wait();
    assert_eq!(
        std::os::unix::process::ExitStatusExt::signal(&f.status),
        Some(libc::SIGKILL)
    );
    let second = e2e::run(
        "monitor 2",
        Command::new(bin("monitor"))
            .args(["attach", "--no-plots", "--deployment", &dep, "--out"])
            .arg(dir.join("a2")),
        Duration::from_secs(40),
    );
    assert!(
        second.status.success(),
        "{}",
        String::from_utf8_lossy(&second.stderr)
    );
    let (p, c, w) = (plant.wait(), ctrl.wait(), witness.wait());
    let plant_err = String::from_utf8_lossy(&p.stderr);
    assert!(p.status.success(), "plant: {plant_err}");
    assert!(
        c.status.success(),
        "controller: {}",
        String::from_utf8_lossy(&c.stderr)
    );
    assert!(
        w.status.success(),
        "witness: {}",
        String::from_utf8_lossy(&w.stderr)
    );
    // The loop ran to its end, and the new monitor's view of it has no gap.
    assert!(
        plant_err.contains("stopped after 4000 cycles"),
        "{plant_err}"
    );
    let s = e2e::summary(&dir.join("a2"));
    let seen = s["cycles"].as_u64().unwrap();
    assert!(
        seen > 1000,
        "the second monitor followed the loop ({seen} cycles)"
    );
    let seq = s["sequence"].as_array().unwrap();
    let truth = seq.iter().find(|x| x[0] == "truth").unwrap();
    assert_eq!(
        truth[1]["lost"].as_u64().unwrap(),
        0,
        "no truth lost while attached"
    );
    // The witness saw every cycle, so its miss runs are the plant's: as many misses, and the
    // longest run the plant counted.
    let wr = e2e::miss_runs(&dir.join("w"));
    // Its node is up before the controller starts, but its subscriptions may come a few cycles
    // later on a loaded host (round 5 of a loaded repeat: from k = 7): then it cannot account
    // for every miss, and the run is tried again.
    if wr.contiguous && wr.first_k > 0 && wr.last_k == 3999 {
        return Err(format!(
            "the witness began at k = {}, after the loop had started",
            wr.first_k
        ));
    }
    assert!(
        wr.contiguous && wr.first_k == 0 && wr.last_k == 3999,
        "the witness saw k = {}..{} (contiguous: {})",
        wr.first_k,
        wr.last_k,
        wr.contiguous
    );
    let closing = plant_err
        .lines()
        .find(|l| l.contains("stopped after 4000 cycles: "))
        .unwrap_or_else(|| panic!("{plant_err}"));
    let field = |after: &str| -> u64 {
        closing
            .split(after)
            .nth(1)
            .and_then(|r| r.split(|c: char| !c.is_ascii_digit()).next())
            .and_then(|n| n.parse().ok())
            .unwrap_or_else(|| panic!("no {after:?} in {closing}"))
    };
    let (misses, longest) = (field("cycles: "), field("longest run "));
    let seen_longest = wr.runs.iter().map(|r| r.1).max().unwrap_or(0);
    let seen_misses: u64 = wr.runs.iter().map(|r| r.1).sum();
    assert_eq!(
        (seen_misses, seen_longest),
        (misses, longest),
        "the witness's misses and longest run against the plant's: {closing}"
    );
    // The kill cost the loop nothing: the controller was never silent for more than 5 cycles
    // in a row from the kill (the plant was at k_kill just before it) until the second monitor
    // had followed the loop, and a full subscriber buffer past the kill (where a dead reader's
    // full queue would hold a publisher up), so no safe torque either. Single misses are the
    // machine's (counted, not required to be zero), and so is a longer run away from the
    // kill: it is reported.
    let second_from = e2e::miss_runs(&dir.join("a2")).first_k;
    let window = k_kill..=(second_from + 100).max(k_kill + 1200);
    let near = |r: &&(u64, u64)| r.0 <= *window.end() && r.0 + r.1 > *window.start();
    if let Some(&(k0, len)) = wr.runs.iter().filter(|r| r.1 > 5).find(near) {
        let worst_us: f64 = closing
            .split("worst wake-up ")
            .nth(1)
            .and_then(|r| r.split(' ').next())
            .and_then(|n| n.parse().ok())
            .unwrap_or_else(|| panic!("no worst wake-up in {closing}"));
        let whose = if worst_us >= 1000.0 * (len - 1) as f64 {
            "the plant itself woke late at least once"
        } else {
            "the plant was on time: the controller was silent"
        };
        return Err(format!(
            "a run of {len} missed cycles from k = {k0}, within k = {window:?} of the kill at {k_kill} ({whose}, worst wake-up {worst_us} µs): {closing}"
        ));
    }
    let far: Vec<_> = wr.runs.iter().filter(|r| r.1 > 5).collect();
    eprintln!(
        "plant deadline misses over the run: {misses} (longest run {longest}); runs over 5 cycles away from the kill's k = {window:?}: {far:?}; second monitor saw {seen} cycles"
    );
    Ok(())
}

#[test]
fn monitor_results_writes_a_table_whose_numbers_come_from_the_runs() {
    // Its lockstep runs take both cores for a minute: not beside a test that measures time.
    let _rt = rt_exclusive();
    let dir = tmp("results");
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    let out = dir.join("RESULTS.md");
    let o = Command::new(bin("monitor"))
        .args([
            "results",
            "--seeds",
            "1",
            "--duration",
            "1.5",
            "--scenarios",
        ])
        .arg(root.join("scenarios"))
        .arg("--out")
        .arg(&out)
        .arg("--figures")
        .arg(dir.join("figs"))
        // a hang guard only: beside `stress-ng --cpu 2` and another `monitor results` it took
        // over 300 s
        .output_within(900);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = std::fs::read_to_string(&out).unwrap();
    assert!(
        dir.join("figs/fig2-bode.png").exists()
            && dir.join("figs/paper-payload-hp30/m_estimate.png").exists()
    );
    // The table's "paper-nominal | none | mf" row must equal an independent `monitor sim` of the same case.
    let row = md
        .lines()
        .find(|l| l.starts_with("| paper-nominal | none | mf |"))
        .unwrap_or_else(|| panic!("{md}"));
    let printed = row
        .split('|')
        .nth(4)
        .unwrap()
        .split('/')
        .next()
        .unwrap()
        .trim();
    let cell: f64 = printed.parse().unwrap();
    let scen = dir.join("nominal.toml");
    let text = std::fs::read_to_string(root.join("scenarios/paper-nominal-noisefree.toml"))
        .unwrap()
        .replace("duration_s = 8.0", "duration_s = 1.5");
    std::fs::write(&scen, text).unwrap();
    let sim = Command::new(bin("monitor"))
        .arg("sim")
        .arg(&scen)
        .arg("--out")
        .arg(dir.join("sim"))
        .arg("--no-plots")
        .output_within(300);
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("sim/summary.json")).unwrap())
            .unwrap();
    let max = s["tracking"]["overall"]["max"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .fold(0.0, f64::max);
    assert!(sim.status.success());
    assert!(
        (cell - max).abs() <= 0.00005 + 1e-3 * max,
        "table {cell} vs sim {max}"
    );
    // The same figure computed here from the rows alone (q and q_ref of signals.csv, printed to
    // 1e-9 rad), not by the monitor's tracking code: the table's cell is it to the decimals it
    // prints.
    let sim_dir = dir.join("sim");
    let rows = e2e::signal_rows(&sim_dir);
    let col = |name: &str| e2e::signal_col(&sim_dir, name);
    let (t, q, r) = (
        col("t"),
        [col("q1"), col("q2")],
        [col("q1_ref"), col("q2_ref")],
    );
    let num = |x: &str| x.parse::<f64>().unwrap_or(f64::NAN);
    let mut by_hand = 0.0f64;
    let mut judged = 0;
    for v in &rows {
        if num(&v[t]) >= 0.5 - 1e-9 {
            judged += 1;
            for j in 0..2 {
                by_hand = by_hand.max((num(&v[q[j]]) - num(&v[r[j]])).abs());
            }
        }
    }
    assert!(judged >= 999, "{judged} rows from 0.5 s to 1.5 s");
    let decimals = printed.split('.').nth(1).map_or(0, str::len) as i32;
    assert!(
        (cell - by_hand).abs() <= 0.5 * 10f64.powi(-decimals) + 2e-9,
        "table {printed} vs {by_hand} from signals.csv"
    );
    // Diverged runs are shown as such (fd under noise).
    let fd = md
        .lines()
        .find(|l| l.starts_with("| paper-nominal | hp30 | fd |"))
        .unwrap();
    assert!(fd.contains("**1 of 1**"), "{fd}");
}

/// The shape of `monitor bench`'s markdown: each table's header line, then the first cell of
/// each of its rows (the row's name; the other cells are figures).
fn bench_shape(md: &str) -> Vec<String> {
    let lines: Vec<&str> = md.lines().collect();
    let mut out = Vec::new();
    for (i, l) in lines.iter().enumerate() {
        if !l.starts_with('|') || l.starts_with("|---") {
            continue;
        }
        if lines.get(i + 1).is_some_and(|n| n.starts_with("|---")) {
            out.push(l.to_string());
        } else {
            let name = l.split('|').nth(1).unwrap_or("").trim();
            // "plant alone"'s one row is named by its count of cycles.
            out.push(
                name.trim_start_matches(|c: char| c.is_ascii_digit())
                    .trim()
                    .to_string(),
            );
        }
    }
    out
}

#[test]
fn monitor_bench_measures_floors_and_loop_in_one_run() {
    let _rt = rt_exclusive();
    let dir = tmp("bench");
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    let out = dir.join("bench.md");
    let o = Command::new(bin("monitor"))
        .args(["bench", "--cycles", "300", "--scenario"])
        .arg(root.join("scenarios/paper-payload-noisefree.toml"))
        .arg("--out")
        .arg(&out)
        .arg("--json")
        .arg(dir.join("bench.json"))
        .output_within(300);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = std::fs::read_to_string(&out).unwrap();
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("bench.json")).unwrap()).unwrap();
    let transports: Vec<&str> = j["pingpong"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["transport"].as_str().unwrap())
        .collect();
    assert_eq!(transports, ["iox-poll", "iox-event", "uds"]);
    let waits: Vec<&str> = j["loops"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["wait"].as_str().unwrap())
        .collect();
    assert_eq!(waits, ["event", "sleep-poll", "poll"]);
    // Each loop is measured from the plant's first tick (the processes start once the attach's
    // subscribers exist) over at least the 300 cycles asked for, and every joined cycle either
    // has a sensor-to-actuator latency or is counted as never answered.
    for l in j["loops"].as_array().unwrap() {
        let n = |key: &str| l[key].as_u64().unwrap_or_else(|| panic!("no {key} in {l}"));
        assert_eq!(l["first_k"].as_u64(), Some(0), "{l}");
        assert!(n("joined_cycles") >= 300, "{l}");
        assert_eq!(n("cycles") + n("never_answered"), n("joined_cycles"), "{l}");
        assert!(l["s2a_p99_us"].as_f64().unwrap() > 0.0, "{l}");
        assert!(l["deadline_misses"].is_u64() && l["timer_floor_overruns"].is_u64());
        let cpu = l["cpu_percent_plant"].as_f64().unwrap();
        assert!(cpu > 0.0 && cpu.is_finite(), "{l}");
    }
    assert!(j["timer_floor"]["p99_us"].as_f64().unwrap() > 0.0);
    // The plant alone missed every command and still woke for every tick from its first.
    let alone = &j["plant_alone"];
    assert_eq!(alone["first_k"].as_u64(), Some(0), "{alone}");
    assert!(alone["joined_cycles"].as_u64().unwrap() >= 300, "{alone}");
    assert_eq!(
        alone["cycles"].as_u64(),
        alone["joined_cycles"].as_u64(),
        "{alone}"
    );
    assert_eq!(alone["deadline_misses"].as_u64(), alone["cycles"].as_u64());
    for row in [
        "ping-pong iox-poll",
        "ping-pong iox-event",
        "ping-pong uds",
        "timer floor",
        "loop wait=event: sensor-to-actuator",
        "loop wait=poll: controller cycle",
        "plant alone",
        "Lockstep speed",
    ] {
        assert!(md.contains(row), "{row} missing:\n{md}");
    }
    // BENCHMARKS.md records a run of this command: its tables have the rows and columns the
    // bench prints now (the figures are that run's; they are measurements, never compared).
    let bm = std::fs::read_to_string(root.join("BENCHMARKS.md")).unwrap();
    let recorded: String = bm
        .lines()
        .skip_while(|l| !l.starts_with("`monitor bench --cycles"))
        .take_while(|l| !l.starts_with("Lockstep speed"))
        .map(|l| format!("{l}\n"))
        .collect();
    assert_eq!(
        bench_shape(&md),
        bench_shape(&recorded),
        "BENCHMARKS.md's recorded `monitor bench` tables are stale: re-run it and paste its output"
    );
    // Every measurement counted samples (figures are reported, never asserted).
    let counts: Vec<u64> = md
        .lines()
        .filter(|l| l.starts_with("| ping-pong") || l.starts_with("| timer floor"))
        .map(|l| l.split('|').nth(2).unwrap().trim().parse().unwrap())
        .collect();
    assert_eq!(counts.len(), 4);
    assert!(counts.iter().all(|c| *c > 250), "{counts:?}");
}

#[test]
fn a_real_time_run_is_the_lockstep_trajectory_through_its_misses() {
    let _rt = rt_exclusive();
    // docs/design.md §1: with the timing contract the physics does not depend on scheduling
    // luck. A miss changes what the plant applied, not what the code computes: the lockstep
    // following the live run (`monitor sim --as-run`: its misses, the samples its controller
    // saw and answered) computes every row of it, and the report, misses or not. A run without
    // a miss is the plain lockstep's too (the scenario alone decides it); that comparison
    // needs a run without a miss, which a loaded machine may not give: it is made when one
    // comes, and `as_run` unit tests hold that the two lockstep runs agree without misses.
    let dir = tmp("equiv");
    let dep = format!("eq{}", std::process::id());
    let scen = dir.join("eq.toml");
    std::fs::write(&scen, format!("name = \"eq\"\nduration_s = 2.0\nseed = 7\ndeployment = \"{dep}\"\n[plant]\n[plant.noise.q]\nkind = \"hp30\"\n[plant.noise.tau]\nkind = \"hp30\"\n[controller]\nwindow_s = 0.1\n")).unwrap();
    e2e::monitor_sim(&scen, &dir.join("sim"), None);
    let sim_report = std::fs::read_to_string(dir.join("sim/report.txt")).unwrap();
    let mut misses_seen = Vec::new();
    for attempt in 0..3 {
        let live_dir = dir.join(format!("live{attempt}"));
        e2e::monitor_run(&scen, &live_dir);
        let s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(live_dir.join("summary.json")).unwrap())
                .unwrap();
        let misses = s["deadline_misses"]["count"].as_u64().unwrap();
        // Same seed, same code, same commands where they arrived: every column agrees to the
        // printed digit, the controller's (q_ref, M̄, N̄, cond, flags) as well as the plant's.
        let followed = dir.join(format!("as-run{attempt}"));
        e2e::sim_as_run(&scen, &live_dir, &followed);
        let (rows, missed) = e2e::same_rows(&live_dir, &followed, "as run");
        assert_eq!(
            missed as u64, misses,
            "the rows' MISSED flags and the report's count"
        );
        let live_report = std::fs::read_to_string(live_dir.join("report.txt")).unwrap();
        let followed_report = std::fs::read_to_string(followed.join("report.txt")).unwrap();
        assert_eq!(
            e2e::report_without_timing(&live_report),
            e2e::report_without_timing(&followed_report),
            "the live report and the lockstep's that followed it differ beyond timing"
        );
        eprintln!("attempt {attempt}: all {rows} rows and the report as run, {misses} misses");
        misses_seen.push(misses);
        if misses > 0 {
            continue;
        }
        e2e::same_rows(&live_dir, &dir.join("sim"), "plain lockstep");
        assert_eq!(
            e2e::report_without_timing(&live_report),
            e2e::report_without_timing(&sim_report),
            "the live report and monitor sim's differ beyond timing"
        );
        eprintln!("and without a miss, the plain lockstep's");
        return;
    }
    // every try was compared whole through its misses; the plain lockstep's identity with
    // the followed one is held by the unit tests
    eprintln!("no run without a miss in 3 tries ({misses_seen:?} misses): compared as run only");
}

/// The same 7-joint arm in other units runs live as three processes with the defaults, as the
/// lockstep runs it: the published Panda at s = 0.01 (its moving mass 0.17 kg) and s = 100
/// (1 700 kg), `[plant] mass_scale`, no controller setting but the scheme. Commissioning,
/// estimator and law are the same code either way, so the live run is the lockstep's that
/// follows it (`monitor sim --as-run`: its misses, what its controller saw and answered), every
/// column of `signals.csv` to the printed digit, and the same commissioning line.
#[test]
fn a_light_and_a_heavy_copy_of_a_seven_joint_arm_run_live_as_in_lockstep() {
    let _rt = rt_exclusive();
    let root = e2e::repo_root();
    let shipped =
        std::fs::read_to_string(root.join("scenarios/published-franka_panda.toml")).unwrap();
    let urdf = root.join("models/published/franka_panda.urdf");
    for s in [0.01, 100.0] {
        let dir = tmp(&format!("scaled-{s}"));
        let dep = format!("sc{}{}", std::process::id(), (s * 100.0) as u64);
        let text = shipped
            .replace(
                "model = \"../models/published/franka_panda.urdf\"",
                &format!(
                    "model = {:?}\nmass_scale = {s:?}",
                    urdf.display().to_string()
                ),
            )
            .replace(
                "duration_s = 8",
                &format!("duration_s = 2\ndeployment = \"{dep}\""),
            );
        assert!(
            text.contains("mass_scale"),
            "the scenario's model line moved"
        );
        let scen = dir.join("scaled.toml");
        std::fs::write(&scen, text).unwrap();
        e2e::monitor_sim(&scen, &dir.join("sim"), None);
        let report = std::fs::read_to_string(dir.join("sim/report.txt")).unwrap();
        assert!(report.contains("commissioning"), "{report}");
        let live_dir = dir.join("live");
        e2e::monitor_run(&scen, &live_dir);
        let followed = dir.join("as-run");
        e2e::sim_as_run(&scen, &live_dir, &followed);
        let (rows, missed) = e2e::same_rows(&live_dir, &followed, &format!("s = {s}"));
        let line = |r: &str| {
            r.lines()
                .skip_while(|l| !l.starts_with("commissioning"))
                .nth(1)
                .unwrap_or("")
                .to_string()
        };
        let live_report = std::fs::read_to_string(live_dir.join("report.txt")).unwrap();
        let followed_report = std::fs::read_to_string(followed.join("report.txt")).unwrap();
        // the same commissioning, in the same words; without a miss, the plain lockstep's too
        assert!(!line(&live_report).is_empty(), "s = {s}: {live_report}");
        assert_eq!(line(&live_report), line(&followed_report), "s = {s}");
        if missed == 0 {
            assert_eq!(line(&live_report), line(&report), "s = {s}");
            e2e::same_rows(&live_dir, &dir.join("sim"), &format!("s = {s}, plain"));
        }
        eprintln!("s = {s}: all {rows} rows as run ({missed} missed)");
    }
}
