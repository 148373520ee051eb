//! Faults injected into real runs (real binaries, real iceoryx2, a real 1 kHz clock): a stalled
//! controller (SIGSTOP/SIGCONT), a killed controller and its replacement, a killed plant, a
//! plant alone, stop signals, and parameter requests that time out. Every test asserts counts
//! and orderings (rows, misses, safe-torque cycles, changes, exit statuses), never a wall-clock
//! maximum; every child has a deadline.

use e2e::*;
use std::process::{Command, Stdio};
use std::time::Duration;

const SECS: fn(u64) -> Duration = Duration::from_secs;

/// docs/design.md §1 with K = 20: a silence of g ≥ K cycles gives g − K + 1 safe-torque cycles.
const K: u64 = 20;

#[test]
fn a_stalled_controller_leaves_a_report_in_k_order_with_exactly_the_scenarios_changes() {
    // a live loop: one at a time, so two SCHED_FIFO loops never share the two cores
    let _rt = rt_exclusive();
    let dir = tmp("stall");
    let dep = deployment("stall");
    let scen = scenario(
        &dir,
        "stall",
        &format!(
            r#"name = "stall"
duration_s = 6.0
deployment = "{dep}"
[plant]
[controller]
window_s = 0.1
[[timeline]]
t = 2.0
set = {{ ZZ1R = 8.0 }}
[[timeline]]
t = 5.0
set = {{ ZZ1R = 5.0 }}
"#
        ),
    );
    let out = dir.join("report");
    let mut mon = spawn_monitor_run(&scen, &out, SECS(60));
    let ctrl = pid_of(&dep, "controller", SECS(20));
    let stop = |ms: u64| {
        // SAFETY: signals the controller process of this test's own run.
        unsafe { libc::kill(ctrl, libc::SIGSTOP) };
        std::thread::sleep(Duration::from_millis(ms));
        unsafe { libc::kill(ctrl, libc::SIGCONT) };
    };
    // 60 ms just before the first change, then 1.5 s between the changes.
    let k60 = wait_for_k_of(&dep, 1900, SECS(20), Some(&mut mon));
    stop(60);
    let k60_after = plant_k(&dep).expect("the plant runs on");
    // The plant's k just before the stop and just after it bracket where the stall began
    // (asking takes a while on a loaded machine, so no fixed window is assumed).
    let k_before = wait_for_k(&dep, 3000, SECS(20));
    stop(1500);
    let k_after = plant_k(&dep).expect("the plant runs on");
    let o = mon.wait();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "monitor run failed: {stderr}");

    let s = summary(&out);
    // Exactly the two changes, in k order.
    let ch: Vec<u64> = s["parameter_changes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c[0].as_u64().unwrap())
        .collect();
    assert_eq!(ch.len(), 2, "changes {ch:?}");
    // Each sent 4 cycles ahead of its t (2 s, 5 s) and handed to the loop by the plant's
    // parameter thread within a few cycles; 250 leave room for a host stall.
    assert!(
        (1990..2250).contains(&ch[0]) && (4990..5250).contains(&ch[1]),
        "changes {ch:?}"
    );
    // One signals row per cycle, in k order.
    let rows = signal_rows(&out);
    let cycles = s["cycles"].as_u64().unwrap();
    assert_eq!(cycles, 6000);
    assert_eq!(rows.len() as u64, cycles);
    let (kc, fc, ec) = (
        e2e::signal_col(&out, "k"),
        e2e::signal_col(&out, "flags"),
        e2e::signal_col(&out, "epoch"),
    );
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(
            r[kc].parse::<u64>().unwrap(),
            i as u64,
            "row {i} out of order"
        );
    }
    // The epoch column changes exactly at the two changes.
    let steps: Vec<u64> = rows
        .windows(2)
        .filter(|w| w[0][ec] != w[1][ec])
        .map(|w| w[1][kc].parse().unwrap())
        .collect();
    assert_eq!(steps, ch);
    // Interval logs go forward in time.
    for m in ["sensor_to_actuator", "wakeup", "controller_cycle"] {
        let log = std::fs::read(out.join(format!("{m}.hlog"))).unwrap();
        let starts: Vec<f64> =
            hdrhistogram::serialization::interval_log::IntervalLogIterator::new(&log)
                .filter_map(|e| match e {
                    Ok(hdrhistogram::serialization::interval_log::LogEntry::Interval(i)) => {
                        Some(i.start_timestamp().as_secs_f64())
                    }
                    _ => None,
                })
                .collect();
        assert!(starts.len() >= 5, "{m}: {} intervals", starts.len());
        assert!(starts.windows(2).all(|w| w[1] >= w[0]), "{m}: {starts:?}");
    }
    // The longest miss run covers the 1.5 s stall, and the accounting agrees with itself.
    let dm = &s["deadline_misses"];
    let longest = dm["longest_run"].as_u64().unwrap();
    let from = dm["longest_run_start_k"].as_u64().unwrap();
    assert!(longest >= 1400, "longest run {longest}");
    assert!(
        (k_before..=k_after).contains(&from),
        "longest run from k = {from}, the stop was between k = {k_before} and {k_after}"
    );
    let silent = periods(&s, "controller_silent");
    let safe = periods(&s, "safe_torque");
    let big = silent.iter().max_by_key(|p| p.2).copied().unwrap();
    // The command that ends the stall answers the newest queued sample after the controller has
    // drained its queue, so it may itself be late: a miss the monitor saw a command for.
    assert!(
        big.2 + 1 >= longest,
        "silent {big:?} vs longest miss run {longest}"
    );
    // (for the same reason the safe torque may end one cycle after the silence: a clean-clone
    // CI run had silent 3011–4509, safe 3030–4510, longest miss run 1500)
    let safe_in_big: Vec<_> = safe
        .iter()
        .filter(|p| p.0 >= big.0 && p.1 <= big.1 + 1)
        .collect();
    assert_eq!(safe_in_big.len(), 1, "{safe:?} in {big:?}");
    assert_eq!(
        safe_in_big[0].2,
        longest - K + 1,
        "safe torque = run − K + 1"
    );
    // The 60 ms stall: a silence of about 60 cycles that began between the plant's k just
    // before the stop and just after it, before the long one (SIGSTOP lands within a few ms; a
    // machine stall may lengthen it, not shorten it below the 60 ms the controller was
    // stopped), with the safe torque from its K-th miss. (A host stall of over 50 ms elsewhere
    // is a silence of its own: this host has had spells with wake-ups 66 ms late.)
    let short: Vec<_> = silent
        .iter()
        .filter(|p| (k60..=k60_after).contains(&p.0) && p.1 < big.0 && p.2 >= 50)
        .collect();
    assert_eq!(
        short.len(),
        1,
        "the 60 ms stall, begun in k = {k60}..={k60_after}: {silent:?}"
    );
    let short = short[0];
    assert!(short.2 <= 400, "the 60 ms stall silenced {short:?}");
    let safe_in_short: Vec<_> = safe
        .iter()
        .filter(|p| p.0 >= short.0 && p.1 <= short.1 + 1)
        .collect();
    assert_eq!(safe_in_short.len(), 1, "{safe:?} in {short:?}");
    assert!(
        (short.2 - K + 1..=short.2 - K + 2).contains(&safe_in_short[0].2),
        "safe torque {:?} = silence {short:?} − K + 1",
        safe_in_short[0]
    );
    let safe_total: u64 = safe.iter().map(|p| p.2).sum();
    assert_eq!(dm["safe_torque_cycles"].as_u64().unwrap(), safe_total);
    // Rows without telemetry are there, flagged, with the truth kept.
    let no_tel = rows
        .iter()
        .filter(|r| r[fc].parse::<u32>().unwrap() & (1 << 24) != 0)
        .count() as u64;
    assert!(no_tel >= big.2, "{no_tel} rows without telemetry");

    // The recording: the four stream channels with their schemas, one sample and one truth per
    // cycle in k order, both changes.
    let rec = monitor::recording::Recording::open(&out.join("recording.mcap")).unwrap();
    for t in [
        "/ramp/samples",
        "/ramp/commands",
        "/ramp/telemetry",
        "/ramp/truth",
    ] {
        let (schema, enc, msg) = rec.channels.get(t).unwrap_or_else(|| panic!("no {t}"));
        assert!(schema.starts_with("ramp."), "{t}: {schema}");
        assert_eq!(
            (enc.as_str(), msg.as_str()),
            ("protobuf", "protobuf"),
            "{t}"
        );
    }
    assert!(
        rec.samples.iter().map(|x| x.k).eq(0..cycles),
        "samples not one per cycle in order"
    );
    assert!(
        rec.truth.iter().map(|x| x.k).eq(0..cycles),
        "truth not one per cycle in order"
    );
    assert_eq!(
        rec.param_changes.iter().map(|c| c.k).collect::<Vec<_>>(),
        ch
    );
    assert!(rec.scenario.is_some());
    // Replay through the controller library: every recorded command identical, across the
    // 1.5 s stall (whose oldest samples the controller's queue dropped: skipped as it did).
    let o = Command::new(bin("monitor"))
        .arg("replay")
        .arg(&out)
        .output_within(120);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "replay: {text}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let num = |text: &str, key: &str| -> u64 {
        text.split(key)
            .next()
            .and_then(|a| a.rsplit(' ').next())
            .and_then(|n| n.parse().ok())
            .unwrap_or_else(|| panic!("{key:?} in {text}"))
    };
    let compared = num(&text, " commands compared");
    assert_eq!(num(&text, " differ"), 0, "{text}");
    // Every command the controller answered is compared (a command it never sent cannot be):
    // exactly the answered cycles, whatever the machine's stalls dropped from its queue.
    assert_eq!(
        compared,
        num(&text, " answered cycles"),
        "not every answered cycle was compared: {text}"
    );
    // Every cycle whose command the live monitor saw is compared: the stalls' silences and
    // whatever else a loaded machine left unanswered are the live report's own count, exactly.
    let never_answered = s["never_answered"].as_u64().unwrap();
    assert!(
        never_answered >= big.2 + short.2,
        "{never_answered} unanswered, silences {} and {}",
        big.2,
        short.2
    );
    assert_eq!(
        compared + never_answered,
        cycles,
        "{compared} of {cycles} compared, {never_answered} never answered (silences {} and {} \
         cycles): {text}",
        big.2,
        short.2
    );
    assert!(text.contains("never received"), "{text}");
    // Replayed against another controller (T = 0.12 s instead of 0.1 s): differences, exit 1.
    let other_text = std::fs::read_to_string(&scen)
        .unwrap()
        .replace("window_s = 0.1", "window_s = 0.12");
    let other = scenario(&dir, "other", &other_text);
    let o = Command::new(bin("monitor"))
        .arg("replay")
        .arg(&out)
        .arg("--scenario")
        .arg(&other)
        .output_within(120);
    let text = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(1), "{text}");
    assert!(
        text.contains("NOT identical") && num(&text, " differ") > 1000,
        "{text}"
    );
    // The plant too: the lockstep that follows the run (its misses, the samples its controller
    // saw and answered, the changes at their k) computes every row of it, through both stalls
    // and their safe torque, and the same report beyond timing.
    let followed = dir.join("as-run");
    e2e::sim_as_run(&scen, &out, &followed);
    let (n, missed) = e2e::same_rows(&out, &followed, "the stalled run");
    assert_eq!(n as u64, cycles);
    assert_eq!(missed as u64, dm["count"].as_u64().unwrap());
    let f = summary(&followed);
    assert_eq!(
        f["deadline_misses"], s["deadline_misses"],
        "the followed run's misses"
    );
    assert_eq!(f["events"]["safe_torque"], s["events"]["safe_torque"]);
    assert_eq!(
        e2e::report_without_timing(&std::fs::read_to_string(out.join("report.txt")).unwrap()),
        e2e::report_without_timing(&std::fs::read_to_string(followed.join("report.txt")).unwrap()),
    );
}

#[test]
fn a_plant_alone_ticks_to_its_end_in_every_wait_mode() {
    // a live loop: one at a time, so two SCHED_FIFO loops never share the two cores
    let _rt = rt_exclusive();
    let dir = tmp("alone");
    for wait in ["event", "sleep-poll", "poll"] {
        let dep = deployment(&format!("alone{}", wait.len()));
        let scen = scenario(
            &dir,
            wait,
            &format!("duration_s = 2.0\ndeployment = \"{dep}\"\n[plant.safety]\nbudget_us = 900\n[controller]\n"),
        );
        let mut attach = Guarded::spawn(
            "monitor attach",
            Command::new(bin("monitor"))
                .args(["attach", "--no-plots", "--deployment", &dep, "--out"])
                .arg(dir.join(format!("a-{wait}")))
                .arg("--scenario")
                .arg(&scen)
                .stdout(Stdio::null())
                .stderr(Stdio::piped()),
            SECS(60),
        );
        // The attach is up (its node is in the deployment) before the plant starts, so it
        // sees every cycle.
        wait_for_nodes(&dep, 1, SECS(20), &mut attach);
        let o = run(
            "plant",
            Command::new(bin("plant"))
                // Waits 1 s for a controller that never comes.
                .args(["run", "--wait", wait, "--wait-controller", "1", "--config"])
                .arg(&scen),
            SECS(30),
        );
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{wait}: {err}");
        assert!(
            err.contains("stopped after 2000 cycles: 2000 deadline misses"),
            "{wait}: {err}"
        );
        let a = attach.wait();
        assert!(
            a.status.success(),
            "{wait}: attach {}",
            String::from_utf8_lossy(&a.stderr)
        );
        let s = summary(&dir.join(format!("a-{wait}")));
        let truth = s["sequence"]
            .as_array()
            .unwrap()
            .iter()
            .find(|x| x[0] == "truth")
            .unwrap()[1]
            .clone();
        // Every tick was published: the attach saw a gap-free truth stream to the end.
        assert_eq!(truth["lost"].as_u64().unwrap(), 0, "{wait}");
        assert_eq!(
            s["cycles"].as_u64().unwrap(),
            truth["received"].as_u64().unwrap()
        );
        // Up before the plant's first cycle, the attach saw every one of them.
        assert_eq!(s["cycles"].as_u64(), Some(2000), "{wait}");
        // With --scenario the report judges by the scenario's budget, not the default.
        assert_eq!(s["budget_us"].as_f64(), Some(900.0), "{wait}");
        // No controller at all: from the K-th miss on, every cycle is safe torque.
        let safe = periods(&s, "safe_torque");
        assert_eq!(safe, vec![(K - 1, 1999, 2000 - K + 1)], "{wait}");
    }
}

#[test]
fn sigterm_ends_each_process_cleanly_with_and_without_peers() {
    // a live loop: one at a time, so two SCHED_FIFO loops never share the two cores
    let _rt = rt_exclusive();
    let dir = tmp("term");
    let dep = deployment("term");
    let scen = plain_scenario(&dir, "t", &dep, 60.0, "");
    let mut plant = spawn_plant(&scen, &["--wait-controller", "10"], SECS(30));
    let mut ctrl = spawn_controller(&scen, SECS(30));
    let out = dir.join("attach");
    let mut mon = spawn_attach(&dep, &out, SECS(30));
    wait_for_k(&dep, 1000, SECS(20));
    // The monitor first: it writes its report and exits 0; the loop goes on.
    mon.signal(libc::SIGTERM);
    let m = mon.wait();
    assert!(m.status.success(), "{}", String::from_utf8_lossy(&m.stderr));
    assert!(out.join("report.txt").exists() && out.join("signals.csv").exists());
    let k1 = wait_for_k(&dep, 0, SECS(5));
    // Then the controller: it exits 0; the plant holds, goes to safe torque and ticks on.
    ctrl.signal(libc::SIGINT);
    let c = ctrl.wait();
    assert!(c.status.success(), "{}", String::from_utf8_lossy(&c.stderr));
    let k2 = wait_for_k(&dep, k1 + 200, SECS(10));
    assert!(k2 > k1);
    // Then the plant, alone: it ends at its next cycle (within 500 of the k it reported just
    // before the signal, the time to ask it included) and cleans up.
    let k3 = wait_for_k(&dep, k2, SECS(10));
    plant.signal(libc::SIGTERM);
    let p = plant.wait();
    let err = String::from_utf8_lossy(&p.stderr);
    assert!(p.status.success(), "{err}");
    let stopped: u64 = err
        .lines()
        .find_map(|l| {
            l.strip_prefix("plant: stopped after ")?
                .split(' ')
                .next()?
                .parse()
                .ok()
        })
        .unwrap_or_else(|| panic!("no closing line: {err}"));
    eprintln!("the plant stopped {} cycles after k = {k3}", stopped - k3);
    assert!(
        (k3..=k3 + 500).contains(&stopped),
        "the plant stopped after {stopped} cycles, the signal after k = {k3}"
    );
    let left = leftovers(&dep);
    assert!(left.is_empty(), "left behind: {left:?}");
}

#[test]
fn a_killed_controller_costs_exactly_its_gap_and_a_new_one_takes_over() {
    // a live loop: one at a time, so two SCHED_FIFO loops never share the two cores
    let _rt = rt_exclusive();
    let dir = tmp("ckill");
    let dep = deployment("ckill");
    let scen = scenario(
        &dir,
        "c",
        &format!(
            "duration_s = 5.0\ndeployment = \"{dep}\"\n[plant]\n[controller]\nwindow_s = 0.1\n"
        ),
    );
    let out = dir.join("attach");
    let mut mon = spawn_attach(&dep, &out, SECS(60));
    let mut plant = spawn_plant(&scen, &["--wait-controller", "10"], SECS(60));
    let mut first = spawn_controller(&scen, SECS(60));
    wait_for_k(&dep, 1500, SECS(20));
    first.signal(libc::SIGKILL);
    let f = first.wait();
    assert_eq!(
        std::os::unix::process::ExitStatusExt::signal(&f.status),
        Some(libc::SIGKILL)
    );
    wait_for_k(&dep, 2500, SECS(20));
    let mut second = spawn_controller(&scen, SECS(60));
    let p = plant.wait();
    assert!(p.status.success(), "{}", String::from_utf8_lossy(&p.stderr));
    let c2 = second.wait();
    let c2err = String::from_utf8_lossy(&c2.stderr);
    assert!(c2.status.success(), "controller 2: {c2err}");
    assert!(c2err.contains("the plant stopped"), "{c2err}");
    let m = mon.wait();
    assert!(m.status.success(), "{}", String::from_utf8_lossy(&m.stderr));
    let s = summary(&out);
    let silent = periods(&s, "controller_silent");
    let gap = silent.iter().max_by_key(|p| p.2).copied().unwrap();
    assert!(gap.2 >= 900, "gap {gap:?}");
    assert!(gap.0 >= 1400 && gap.1 >= 2400, "gap {gap:?}");
    let safe = periods(&s, "safe_torque");
    // The new controller's first command can itself be late (cold start: a clean-clone CI run
    // had it one cycle past its deadline), which holds the safe torque one cycle longer.
    let in_gap: Vec<_> = safe
        .iter()
        .filter(|p| p.0 >= gap.0 && p.1 <= gap.1 + 1)
        .collect();
    assert_eq!(in_gap.len(), 1, "{safe:?} vs gap {gap:?}");
    let late = in_gap[0].1 as i64 - gap.1 as i64;
    assert!(
        (0..=1).contains(&late),
        "control resumes when the new controller answers: {safe:?} vs {gap:?}"
    );
    let late = late as u64;
    assert_eq!(
        in_gap[0].2,
        gap.2 - K + 1 + late,
        "safe torque = gap − K + 1 (+ a late first command)"
    );
    let dm = &s["deadline_misses"];
    assert!(dm["count"].as_u64().unwrap() >= gap.2);
    assert!(dm["longest_run"].as_u64().unwrap() >= gap.2);
    let deaths = s["events"]["deaths"].as_array().unwrap();
    assert!(
        deaths.iter().any(|d| d["who"] == "controller"),
        "the report names the dead controller: {deaths:?}"
    );
    // The new controller drives to the end: the last second has commands, and the cycles
    // without them are the ones the plant flagged missed (the machine's stalls), not a silence.
    let rows = signal_rows(&out);
    let tail = &rows[rows.len() - 1000..];
    let fc = e2e::signal_col(&out, "flags");
    let flag = |r: &Vec<String>| r[fc].parse::<u32>().unwrap();
    let tail_without = tail.iter().filter(|r| flag(r) & (1 << 24) != 0).count();
    let tail_missed = tail.iter().filter(|r| flag(r) & 1 != 0).count();
    assert!(
        tail_without <= tail_missed + 5,
        "{tail_without} of the last 1000 cycles without telemetry, {tail_missed} missed"
    );
    assert!(
        tail[tail.len() - 100..]
            .iter()
            .any(|r| flag(r) & (1 << 24) == 0),
        "no telemetry in the last 100 cycles"
    );
}

#[test]
fn a_killed_plant_is_named_in_the_report_and_fails_the_run() {
    // a live loop: one at a time, so two SCHED_FIFO loops never share the two cores
    let _rt = rt_exclusive();
    let dir = tmp("pkill");
    let dep = deployment("pkill");
    let scen = plain_scenario(&dir, "p", &dep, 30.0, "");
    let out = dir.join("run");
    let mut mon = spawn_monitor_run(&scen, &out, SECS(40));
    wait_for_k_of(&dep, 1000, SECS(20), Some(&mut mon));
    let plant = pid_of(&dep, "plant", SECS(5));
    // SAFETY: signals the plant process of this test's own run.
    unsafe { libc::kill(plant, libc::SIGKILL) };
    let o = mon.wait();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "monitor run must fail: {err}");
    let report = std::fs::read_to_string(out.join("report.txt")).unwrap();
    assert!(report.contains("RUN FAILED"), "{report}");
    let s = summary(&out);
    let deaths = s["events"]["deaths"].as_array().unwrap();
    assert!(deaths.iter().any(|d| d["who"] == "plant"), "{deaths:?}");
    let cycles = s["cycles"].as_u64().unwrap();
    assert!((1000..30_000).contains(&cycles), "{cycles}");
    assert_eq!(signal_rows(&out).len() as u64, cycles);
    // The controller ended through its own clean-up (it noticed the death, or the launcher
    // stopped it): its closing line counts the cycles it ran, at least every cycle whose
    // command reached the plant in time and no more than the plant ticked, and its pid file
    // is gone. A controller killed or left hanging writes
    // neither.
    let ctrl_log = std::fs::read_to_string(out.join("controller.log")).unwrap();
    let ran: Vec<u64> = ctrl_log
        .lines()
        .filter_map(|l| {
            l.strip_prefix("controller: ")?
                .strip_suffix(" cycles")?
                .parse()
                .ok()
        })
        .collect();
    let fc = e2e::signal_col(&out, "flags");
    let answered = signal_rows(&out)
        .iter()
        .filter(|r| r[fc].parse::<u32>().unwrap() & 1 == 0)
        .count() as u64;
    assert!(
        matches!(ran.as_slice(), [n] if (answered..=cycles).contains(n)),
        "no closing line of {answered} to {cycles} cycles: {ctrl_log}"
    );
    assert!(!pid_path(&dep, "controller").exists(), "{ctrl_log}");
    assert_eq!(plant_k(&dep), None, "no plant answers any more");
}

#[test]
fn a_killed_plant_ends_monitor_attach_with_a_report_and_a_failure() {
    // a live loop: one at a time, so two SCHED_FIFO loops never share the two cores
    let _rt = rt_exclusive();
    let dir = tmp("pkilla");
    let dep = deployment("pkilla");
    let scen = plain_scenario(&dir, "p", &dep, 30.0, "");
    let mut plant = spawn_plant(&scen, &[], SECS(40));
    let mut ctrl = spawn_controller(&scen, SECS(40));
    let out = dir.join("attach");
    let mut mon = spawn_attach(&dep, &out, SECS(40));
    wait_for_k(&dep, 1000, SECS(20));
    plant.signal(libc::SIGKILL);
    let _ = plant.wait();
    // The controller notices by itself (the plant's node is dead) and fails.
    let c = ctrl.wait();
    let cerr = String::from_utf8_lossy(&c.stderr);
    assert_eq!(c.status.code(), Some(2), "{cerr}");
    // "after 100 ms of silence" (docs/realtime.md): the verdict line says how long the stream
    // had been silent; at least the 100 ms it waits, and the test's one wall-clock bound on it,
    // under a second (the machine stalls several ms, not hundreds).
    let silent_ms: f64 = cerr
        .lines()
        .find_map(|l| l.split("the plant died (last sample k = ").nth(1))
        .and_then(|r| r.split(", ").nth(1)?.split(' ').next()?.parse().ok())
        .unwrap_or_else(|| panic!("no verdict line: {cerr}"));
    eprintln!("the controller judged the plant dead after {silent_ms} ms of silence");
    assert!(
        (100.0..1000.0).contains(&silent_ms),
        "{silent_ms} ms: {cerr}"
    );
    let o = mon.wait();
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(String::from_utf8_lossy(&o.stderr).contains("the plant died"));
    let s = summary(&out);
    assert!(s["events"]["deaths"]
        .as_array()
        .unwrap()
        .iter()
        .any(|d| d["who"] == "plant"));
}

#[test]
fn a_parameter_request_that_times_out_reports_the_plants_true_state() {
    // a live loop: one at a time, so two SCHED_FIFO loops never share the two cores
    let _rt = rt_exclusive();
    let dir = tmp("ptimeout");
    let dep = deployment("ptime");
    let scen = plain_scenario(&dir, "p", &dep, 60.0, "");
    let mut plant = spawn_plant(&scen, &[], SECS(90));
    wait_for_k(&dep, 10, SECS(20));
    let get = || -> f64 {
        let o = run(
            "plant get",
            Command::new(bin("plant")).args(["get", "FV1", "--deployment", &dep]),
            SECS(10),
        );
        String::from_utf8_lossy(&o.stdout)
            .lines()
            .find_map(|l| l.strip_prefix("FV1="))
            .unwrap()
            .parse()
            .unwrap()
    };
    let (mut accepted, mut rejected, mut unknown, mut asked) = (0, 0, 0, 0);
    for i in 0..15 {
        // Valid values alternate with invalid ones (friction must be >= 0).
        let v = if i % 3 == 2 {
            -1.0
        } else {
            0.3 + 0.01 * i as f64
        };
        let before = get();
        // 0.2 ms: shorter than the plant's answer (its parameter thread looks every 2 ms).
        let o = run(
            "plant set",
            Command::new(bin("plant")).args([
                "set",
                &format!("FV1={v}"),
                "--timeout",
                "0.0002",
                "--deployment",
                &dep,
            ]),
            SECS(10),
        );
        let after = get();
        // The client waited 0.2 ms, then asked the plant for the outcome of its id.
        if String::from_utf8_lossy(&o.stderr).contains("asked by the request's id") {
            asked += 1;
        }
        match o.status.code() {
            Some(0) => {
                accepted += 1;
                assert_eq!(after, v, "printed accepted, the plant must hold {v}");
            }
            Some(1) => {
                rejected += 1;
                assert_eq!(after, before, "printed rejected, nothing may have changed");
                assert!(String::from_utf8_lossy(&o.stderr).contains("rejected"));
            }
            Some(3) => unknown += 1,
            c => panic!("exit {c:?}: {}", String::from_utf8_lossy(&o.stderr)),
        }
    }
    eprintln!("accepted {accepted}, rejected {rejected}, unknown {unknown}, asked {asked}");
    // The plant's parameter thread looks every 2 ms: most answers cannot come within 0.2 ms,
    // so a client that ignored --timeout (never asking) fails here.
    assert!(
        asked >= 5,
        "the outcome query ran for {asked} of 15 timed-out requests"
    );
    assert_eq!(accepted, 10, "every valid request was applied and said so");
    assert_eq!(rejected, 5);
    plant.signal(libc::SIGTERM);
    assert!(plant.wait().status.success());
}

#[test]
fn sigint_to_monitor_run_stops_the_loop_at_once_and_writes_the_report() {
    // a live loop: one at a time, so two SCHED_FIFO loops never share the two cores
    let _rt = rt_exclusive();
    let dir = tmp("runint");
    let dep = deployment("runint");
    let scen = plain_scenario(&dir, "r", &dep, 60.0, "");
    let out = dir.join("run");
    let mut mon = spawn_monitor_run(&scen, &out, SECS(20));
    let k_signal = wait_for_k_of(&dep, 1000, SECS(20), Some(&mut mon));
    mon.signal(libc::SIGINT);
    let o = mon.wait();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = summary(&out);
    let cycles = s["cycles"].as_u64().unwrap();
    // "at once" (docs/realtime.md): within 500 of the plant's cycles of the k it reported just
    // before the signal (the time to ask it included), in a 60 s scenario.
    eprintln!(
        "the run ended {} cycles after k = {k_signal}",
        cycles - k_signal
    );
    assert!(
        (k_signal..=k_signal + 500).contains(&cycles),
        "{cycles} cycles, the signal after k = {k_signal}"
    );
    assert_eq!(signal_rows(&out).len() as u64, cycles);
    assert_eq!(plant_k(&dep), None, "the plant was stopped with the run");
    let plant_log = std::fs::read_to_string(out.join("plant.log")).unwrap();
    assert!(plant_log.contains("plant: stopped after"), "{plant_log}");
    let left = leftovers(&dep);
    assert!(left.is_empty(), "left behind: {left:?}");
}

#[test]
fn an_observer_alive_before_monitor_run_does_not_make_it_refuse() {
    // a live loop: one at a time, so two SCHED_FIFO loops never share the two cores
    let _rt = rt_exclusive();
    let dir = tmp("observer");
    let dep = deployment("obs");
    let scen = plain_scenario(&dir, "o", &dep, 1.0, "");
    // An observer of the deployment (here a monitor attach waiting for a plant) is up first:
    // its node is in the deployment's node directory.
    let mut watcher = spawn_attach(&dep, &dir.join("watch"), SECS(60));
    wait_for_nodes(&dep, 1, SECS(20), &mut watcher);
    let out = dir.join("run");
    let o = spawn_monitor_run(&scen, &out, SECS(60)).wait();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(summary(&out)["cycles"].as_u64(), Some(1000));
    // The observer saw the run and ended with it.
    let w = watcher.wait();
    assert!(w.status.success(), "{}", String::from_utf8_lossy(&w.stderr));
    assert!(summary(&dir.join("watch"))["cycles"].as_u64().unwrap() > 500);
}

/// A second plant started within 100 ms of the first one's end must get its commands: a sample
/// after the plant's last one (END_OF_RUN), or with k not after the last k, is a new plant, and
/// with `--persist` the controller starts afresh on it at once. A controller that waited for
/// 100 ms of silence instead would take the new k = 0 samples as stale and keep answering the
/// old k (1499 of 1500 misses).
#[test]
fn a_persistent_controller_drives_the_next_plant_after_one_ends() {
    // a live loop: one at a time, so two SCHED_FIFO loops never share the two cores
    let _rt = rt_exclusive();
    until_conclusive(3, persist_once);
}

/// Whether a plant's misses say its controller did not drive it: `Ok` when fewer than half of
/// its `cycles` were missed; `Err(None)` when more were and the plant itself woke under 5 ms
/// late at worst, so the controller left them unanswered (the failure this test is for); and
/// `Err(Some(why))` when the plant woke 5 ms late or more, a host spell that can miss as many
/// by itself (a clean-clone CI run's spell: 2824 of 4000): inconclusive.
fn driven(closing: &str, cycles: u64) -> Result<u64, Option<String>> {
    let after = |key: &str| -> f64 {
        closing
            .split(key)
            .nth(1)
            .and_then(|r| r.split([' ', '(']).next())
            .and_then(|n| n.parse().ok())
            .unwrap_or_else(|| panic!("no {key:?} in {closing:?}"))
    };
    let misses = after(&format!("after {cycles} cycles: ")) as u64;
    let worst_us = after("worst wake-up ");
    if misses * 2 < cycles {
        Ok(misses)
    } else if worst_us < 5000.0 {
        Err(None)
    } else {
        Err(Some(format!(
            "{misses} misses of {cycles} with the plant's worst wake-up {worst_us} µs late: {closing}"
        )))
    }
}

/// The plant's closing line ("stopped after `cycles` cycles: …") in its log `log`.
fn closing_line(log: &str, cycles: u64) -> &str {
    let key = format!("stopped after {cycles} cycles: ");
    log.lines()
        .find(|l| l.contains(&key))
        .unwrap_or_else(|| panic!("no {key:?} in {log}"))
}

#[test]
fn a_plants_misses_judge_its_controller_only_where_the_plant_itself_was_on_time() {
    let line = |m: u64, w: f64| {
        format!("plant: stopped after 1500 cycles: {m} deadline misses (longest run 9), worst wake-up {w} µs")
    };
    assert_eq!(driven(&line(3, 1355.1), 1500), Ok(3));
    assert_eq!(driven(&line(749, 30000.0), 1500), Ok(749));
    assert_eq!(driven(&line(750, 4999.9), 1500), Err(None));
    assert_eq!(driven(&line(1499, 800.0), 1500), Err(None));
    assert!(matches!(driven(&line(1100, 36700.0), 1500), Err(Some(_))));
}

fn persist_once(attempt: u32) -> Result<(), String> {
    let dir = tmp(&format!("persist{attempt}"));
    let dep = deployment(&format!("persist{attempt}"));
    let scen = plain_scenario(&dir, "p", &dep, 1.5, "");
    let mut ctrl = Guarded::spawn(
        "controller --persist",
        Command::new(bin("controller"))
            .args(["run", "--persist", "--config"])
            .arg(&scen)
            .stderr(Stdio::piped()),
        SECS(60),
    );
    // Two plants one after the other; each waits for the controller's publisher.
    let mut answered_in_time = 0;
    for i in 0..2 {
        let p = spawn_plant(&scen, &["--wait-controller", "10"], SECS(30)).wait();
        let err = String::from_utf8_lossy(&p.stderr);
        assert!(p.status.success(), "{err}");
        let closing = closing_line(&err, 1500);
        // Driven, not left to the safe torque: far fewer misses than cycles.
        let misses = match driven(closing, 1500) {
            Ok(m) => m,
            Err(None) => panic!("plant {i}: the controller did not drive it: {closing}"),
            Err(Some(why)) => {
                ctrl.signal(libc::SIGTERM);
                let _ = ctrl.wait();
                return Err(format!("plant {i}: {why}"));
            }
        };
        answered_in_time += 1500 - misses;
    }
    ctrl.signal(libc::SIGTERM);
    let c = ctrl.wait();
    let cerr = String::from_utf8_lossy(&c.stderr);
    assert!(c.status.success(), "{cerr}");
    // The switch to the second plant was seen, by its k = 0 or by the first one's silence
    // (whichever came first: the second plant starts as soon as the first has exited), and the
    // controller started afresh on it: it drove two plants, each from its first sample.
    let switches = cerr.matches("a new plant (sample k = 0").count()
        + cerr.matches("the plant stopped").count();
    assert!(switches >= 1, "{cerr}");
    assert_eq!(
        cerr.matches("controller: drove 2 plants").count(),
        1,
        "{cerr}"
    );
    assert_eq!(cerr.matches("the plant died").count(), 0, "{cerr}");
    // Both plants were answered: about 2 × 1500 cycles.
    let cycles: u64 = cerr
        .lines()
        .find_map(|l| {
            l.strip_prefix("controller: ")?
                .strip_suffix(" cycles")?
                .parse()
                .ok()
        })
        .unwrap_or_else(|| panic!("{cerr}"));
    // Every command a plant took in time is one of the controller's cycles (a late one is a
    // cycle too, and a plant's miss): between the plants' own count and the 3000 samples.
    assert!(
        (answered_in_time..=3000).contains(&cycles),
        "{cycles} cycles, the plants took {answered_in_time} commands in time: {cerr}"
    );
    Ok(())
}

/// The 7-joint URDF arm through the same three binaries: a payload hot-swap mid-run, 7 joints
/// on the wire and in signals.csv, one row per cycle, the change acknowledged once.
#[test]
fn a_seven_joint_urdf_arm_runs_live_with_a_payload_change() {
    // a live loop: one at a time, so two SCHED_FIFO loops never share the two cores
    let _rt = rt_exclusive();
    until_conclusive(3, seven_joint_once);
}

fn seven_joint_once(attempt: u32) -> Result<(), String> {
    let dir = tmp(&format!("panda{attempt}"));
    let dep = deployment(&format!("panda{attempt}"));
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf();
    let text =
        std::fs::read_to_string(root.join("scenarios/panda-payload-noisefree.toml")).unwrap();
    let urdf = root.join("models/panda.urdf");
    let text = text
        .replace(
            "model = \"../models/panda.urdf\"",
            &format!("model = {:?}", urdf.display().to_string()),
        )
        .replace(
            "duration_s = 8.0",
            &format!("duration_s = 3.0\ndeployment = \"{dep}\""),
        )
        .replace("t = 4.0", "t = 1.5");
    assert!(text.contains(&dep) && text.contains("t = 1.5"), "{text}");
    let scen = scenario(&dir, "panda", &text);
    let out = dir.join("run");
    let o = spawn_monitor_run(&scen, &out, SECS(120)).wait();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = summary(&out);
    assert_eq!(s["cycles"].as_u64(), Some(3000));
    assert!(s["failure"].is_null(), "{}", s["failure"]);
    let changes = s["parameter_changes"].as_array().unwrap();
    assert_eq!(changes.len(), 1, "{changes:?}");
    let k = changes[0][0].as_u64().unwrap();
    // The timeline sends an entry LEAD_CYCLES ahead of its t (k = 1500); the plant applies it
    // at its next cycle (a clean-clone CI run: k = 1498).
    // How late after that it holds depends on the host (the launcher's thread and the plant's
    // parameter thread are not real-time): what is exact is that it holds from the k the
    // plant acknowledged to the launcher, which the report lists.
    let earliest = 1500 - monitor::timeline::LEAD_CYCLES + 1;
    assert!(k >= earliest, "change held from k = {k}");
    let report = std::fs::read_to_string(out.join("report.txt")).unwrap();
    assert!(
        report.contains(&format!("accepted, holds from k = {k}")),
        "the plant acknowledged another k than {k}: {report}"
    );
    let header = std::fs::read_to_string(out.join("signals.csv")).unwrap();
    let header = header.lines().next().unwrap().to_string();
    assert!(header.contains("q7") && !header.contains("q8"), "{header}");
    assert_eq!(signal_rows(&out).len(), 3000);
    // Driven, not left to the safe torque: a host stall can cost a few cycles (a repeat run
    // had a 24-cycle miss run, 5 of them at the safe torque), a controller that does not drive
    // the 7-joint samples costs all of them ([`driven`]: a plant that woke 5 ms late or more
    // may have missed half by itself, and the try is then inconclusive).
    let dm = &s["deadline_misses"];
    let safe = dm["safe_torque_cycles"].as_u64().unwrap();
    let plant_log = std::fs::read_to_string(out.join("plant.log")).unwrap();
    let closing = closing_line(&plant_log, 3000);
    let misses = match driven(closing, 3000) {
        Ok(m) => m,
        Err(None) => panic!("the controller did not drive the 7-joint arm: {closing}"),
        Err(Some(why)) => return Err(why),
    };
    assert_eq!(misses, dm["count"].as_u64().unwrap(), "{closing} {dm}");
    assert!(safe <= misses, "{dm}");
    assert!(
        !s["tracking"]["diverged"].as_bool().unwrap_or(true),
        "{}",
        s["tracking"]
    );
    Ok(())
}

#[test]
fn monitor_run_refuses_a_deployment_with_a_live_loop_and_cleans_up_after_a_dead_one() {
    // a live loop: one at a time, so two SCHED_FIFO loops never share the two cores
    let _rt = rt_exclusive();
    let dir = tmp("refuse");
    let dep = deployment("refuse");
    let long = plain_scenario(&dir, "long", &dep, 60.0, "");
    // (a plant alone ticks after waiting --wait-controller s for a controller)
    let mut plant = spawn_plant(&long, &["--wait-controller", "0.2"], SECS(60));
    let k1 = wait_for_k_of(&dep, 200, SECS(20), Some(&mut plant));
    // A second run on the same deployment is refused, naming the live process, and touches
    // nothing: the first plant ticks on.
    let short = plain_scenario(&dir, "short", &dep, 1.0, "");
    let out = dir.join("refused");
    let o = spawn_monitor_run(&short, &out, SECS(30)).wait();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(
        !o.status.success(),
        "a live deployment must be refused: {err}"
    );
    assert!(
        err.contains("in use by a live run") && err.contains("plant"),
        "{err}"
    );
    assert!(!out.join("signals.csv").exists(), "nothing was run");
    assert!(
        wait_for_k(&dep, k1 + 200, SECS(10)) > k1,
        "the live plant ticks on"
    );
    // SIGKILL leaves the plant's node and segments behind ...
    plant.signal(libc::SIGKILL);
    let _ = plant.wait();
    let left = leftovers(&dep);
    assert!(
        left.iter().any(|p| p.starts_with("/dev/shm")),
        "a killed plant leaves its segments: {left:?}"
    );
    // ... which the next run removes before it starts, says so, and leaves nothing itself.
    let out = dir.join("after");
    let o = spawn_monitor_run(&short, &out, SECS(60)).wait();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(o.status.success(), "{err}");
    // (the plant's node, and whichever node of a client the kill left dead with it)
    let cleaned: u32 = err
        .split("removed stale resources of ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no clean-up reported: {err}"));
    assert!(cleaned >= 1, "{err}");
    assert_eq!(signal_rows(&out).len(), 1000);
    let left = leftovers(&dep);
    assert!(left.is_empty(), "left behind: {left:?}");
}

#[test]
fn a_killed_controller_fails_monitor_run_and_the_safe_torque_holds_to_the_end() {
    // a live loop: one at a time, so two SCHED_FIFO loops never share the two cores
    let _rt = rt_exclusive();
    // `monitor run` exited 0 with its controller SIGKILLed 1.3 s in. Now the launcher
    // sees its child die, ends the run at once, names it, and fails; the report accounts for
    // every cycle: one row per cycle, the silence from the kill to the end, and the safe
    // torque from the K-th missed cycle of that silence to the last cycle.
    let dir = tmp("ckillrun");
    let dep = deployment("ckillrun");
    let scen = plain_scenario(&dir, "c", &dep, 30.0, "");
    let out = dir.join("run");
    let mut mon = spawn_monitor_run(&scen, &out, SECS(60));
    let k_before = wait_for_k_of(&dep, 1300, SECS(20), Some(&mut mon));
    let ctrl = pid_of(&dep, "controller", SECS(5));
    // SAFETY: signals the controller process of this test's own run.
    unsafe { libc::kill(ctrl, libc::SIGKILL) };
    let t_kill = std::time::Instant::now();
    let o = mon.wait();
    eprintln!("monitor run ended {:?} after the kill", t_kill.elapsed());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "monitor run must fail: {err}");
    assert!(err.contains("controller exited with signal: 9"), "{err}");
    let report = std::fs::read_to_string(out.join("report.txt")).unwrap();
    assert!(report.contains("RUN FAILED"), "{report}");
    let s = summary(&out);
    let deaths = s["events"]["deaths"].as_array().unwrap();
    assert!(
        deaths.iter().any(|d| d["who"] == "controller"),
        "{deaths:?}"
    );
    let cycles = s["cycles"].as_u64().unwrap();
    assert!(
        cycles < 30_000,
        "the run ended with the controller: {cycles}"
    );
    assert_eq!(signal_rows(&out).len() as u64, cycles, "one row per cycle");
    let silent = periods(&s, "controller_silent");
    let last = *silent.last().expect("a silence");
    assert!(
        last.0 > k_before,
        "the silence starts after the kill: {last:?}"
    );
    assert_eq!(last.1, cycles - 1, "and lasts to the last cycle: {last:?}");
    // The launcher drains 50 ms after noticing: the silence is longer than the K misses, and
    // the run ends "at once" (docs/realtime.md): within 500 of the plant's cycles of the kill.
    assert!(last.2 > K, "{last:?}");
    eprintln!(
        "the run ended {} cycles after the controller's last command",
        last.2
    );
    assert!(
        last.2 <= 500,
        "the run went on for {} cycles after the kill: {last:?}",
        last.2
    );
    let safe = periods(&s, "safe_torque");
    assert_eq!(
        safe.last().copied(),
        Some((last.0 + K - 1, cycles - 1, last.2 - K + 1)),
        "safe torque from the K-th miss of the silence to the end: {safe:?} vs {last:?}"
    );
    eprintln!("checks at {:?}", t_kill.elapsed());
    assert_eq!(plant_k(&dep), None, "the launcher stopped the plant");
    eprintln!("plant_k at {:?}", t_kill.elapsed());
    assert_eq!(leftovers(&dep), Vec::<std::path::PathBuf>::new());
}

/// `monitor run` killed outright (SIGKILL, which it cannot catch): by default its plant and
/// controller get SIGTERM from the kernel (PR_SET_PDEATHSIG) and stop cleanly, with their
/// closing lines, within a few seconds; with `[launch] children_outlive_monitor = true` the loop
/// goes on ticking without its launcher, on purpose.
#[test]
fn a_monitor_run_killed_outright_takes_its_loop_down_unless_told_otherwise() {
    // a live loop: one at a time, so two SCHED_FIFO loops never share the two cores
    let _rt = rt_exclusive();
    for outlive in [false, true] {
        let tag = if outlive { "outlive" } else { "pdeath" };
        let dir = tmp(tag);
        let dep = deployment(tag);
        let extra = if outlive {
            "[launch]\nchildren_outlive_monitor = true\n"
        } else {
            ""
        };
        let scen = plain_scenario(&dir, "p", &dep, 30.0, extra);
        let out = dir.join("run");
        let mut mon = spawn_monitor_run(&scen, &out, SECS(60));
        wait_for_k_of(&dep, 500, SECS(20), Some(&mut mon));
        let plant = pid_of(&dep, "plant", SECS(5));
        let ctrl = pid_of(&dep, "controller", SECS(5));
        mon.signal(libc::SIGKILL);
        let _ = mon.wait();
        let until = std::time::Instant::now() + SECS(10);
        if !outlive {
            while (running(plant) || running(ctrl)) && std::time::Instant::now() < until {
                std::thread::sleep(Duration::from_millis(20));
            }
            eprintln!(
                "the loop was gone {:?} after its launcher's kill",
                SECS(10).saturating_sub(until.saturating_duration_since(std::time::Instant::now()))
            );
            assert!(
                !running(plant) && !running(ctrl),
                "the loop outlived its killed launcher (plant {}, controller {})",
                running(plant),
                running(ctrl)
            );
            let plog = std::fs::read_to_string(out.join("plant.log")).unwrap();
            assert!(plog.contains("plant: stopped after"), "{plog}");
            let clog = std::fs::read_to_string(out.join("controller.log")).unwrap();
            assert!(
                clog.lines()
                    .any(|l| l.starts_with("controller: ") && l.ends_with(" cycles")),
                "{clog}"
            );
            assert_eq!(plant_k(&dep), None);
        } else {
            // Still ticking a second later, controlled.
            let k0 = plant_k(&dep).expect("the plant answers");
            std::thread::sleep(Duration::from_millis(1000));
            let k1 = plant_k(&dep).expect("the plant answers");
            assert!(k1 >= k0 + 500, "the plant stalled: k {k0} → {k1}");
            assert!(running(ctrl), "the controller died with its launcher");
            for pid in [ctrl, plant] {
                // SAFETY: signals this test's own children's children, found by their pid files.
                unsafe { libc::kill(pid, libc::SIGTERM) };
            }
            while (running(plant) || running(ctrl)) && std::time::Instant::now() < until {
                std::thread::sleep(Duration::from_millis(20));
            }
            assert!(
                !running(plant) && !running(ctrl),
                "SIGTERM did not stop the loop"
            );
        }
    }
}

/// One task's scheduling as the kernel reports it in /proc/PID/task/TID/stat: (policy,
/// rt_priority), fields 41 and 40 (after the command name, which may hold spaces).
fn task_sched(pid: i32, tid: &str) -> Option<(u32, u32)> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/task/{tid}/stat")).ok()?;
    let f: Vec<&str> = stat.rsplit_once(')')?.1.split_whitespace().collect();
    Some((f.get(38)?.parse().ok()?, f.get(37)?.parse().ok()?))
}

/// A /proc/PID/status field in kB.
fn status_kb(pid: i32, key: &str) -> u64 {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    s.lines()
        .find_map(|l| {
            l.strip_prefix(key)?
                .trim()
                .strip_suffix(" kB")?
                .trim()
                .parse()
                .ok()
        })
        .unwrap_or_else(|| panic!("no {key} in /proc/{pid}/status"))
}

/// docs/realtime.md: plant and controller default to SCHED_FIFO 80 and 70, mlockall and at most
/// 1 ns of timer slack, on the thread that runs the cycle; their settings threads stay at the
/// normal priority. Read back from the kernel while a `monitor run` ticks, and compared with
/// what each process says it applied. As root every setting must be in force; as another user
/// the kernel refuses them, the log must say so and /proc must show none.
#[test]
fn the_real_time_settings_each_process_reports_are_the_kernels() {
    let _rt = rt_exclusive();
    let dir = tmp("rtread");
    let dep = deployment("rtread");
    let scen = plain_scenario(&dir, "r", &dep, 30.0, "");
    let out = dir.join("run");
    let mut mon = spawn_monitor_run(&scen, &out, SECS(60));
    wait_for_k_of(&dep, 500, SECS(20), Some(&mut mon));
    // SAFETY: geteuid has no preconditions.
    let root = unsafe { libc::geteuid() } == 0;
    let mut seen = Vec::new();
    for (who, prio) in [("plant", 80u32), ("controller", 70)] {
        let pid = pid_of(&dep, who, SECS(5));
        let tasks: Vec<String> = std::fs::read_dir(format!("/proc/{pid}/task"))
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
            .collect();
        let leader = task_sched(pid, &pid.to_string()).unwrap();
        let others: Vec<(String, (u32, u32))> = tasks
            .iter()
            .filter(|t| **t != pid.to_string())
            .filter_map(|t| Some((t.clone(), task_sched(pid, t)?)))
            .collect();
        let slack: u64 = std::fs::read_to_string(format!("/proc/{pid}/timerslack_ns"))
            .unwrap()
            .trim()
            .parse()
            .unwrap();
        let (locked, rss) = (status_kb(pid, "VmLck:"), status_kb(pid, "VmRSS:"));
        eprintln!(
            "{who}: cycle thread policy {} priority {}, {} other threads {:?}, timer slack {slack} ns, VmLck {locked} kB of VmRSS {rss} kB",
            leader.0,
            leader.1,
            others.len(),
            others.iter().map(|o| o.1).collect::<Vec<_>>()
        );
        assert!(!others.is_empty(), "{who}: no settings thread");
        // no other thread of the process competes with the cycle
        assert!(
            others
                .iter()
                .all(|(_, s)| *s == (libc::SCHED_OTHER as u32, 0)),
            "{who}: {others:?}"
        );
        seen.push((who, prio, leader, slack, locked, rss));
    }
    mon.signal(libc::SIGINT);
    let o = mon.wait();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for (who, prio, leader, slack, locked, rss) in seen {
        let log = std::fs::read_to_string(out.join(format!("{who}.log"))).unwrap();
        let says = |what: &str| log.contains(what);
        if root {
            assert_eq!(leader, (libc::SCHED_FIFO as u32, prio), "{who}: {log}");
            // 1 ns asked; a kernel that ignores the slack of real-time tasks (6.18 here)
            // reports 0 for a SCHED_FIFO thread
            assert!(slack <= 1, "{who}: timer slack {slack} ns");
            // mlockall(MCL_CURRENT | MCL_FUTURE): every page mapped is locked, so at least
            // the resident ones
            assert!(locked >= rss, "{who}: VmLck {locked} kB, VmRSS {rss} kB");
            assert!(
                says(&format!("policy=SCHED_FIFO prio={prio}"))
                    && says("mlockall=yes")
                    && says("slack=1ns"),
                "{who} does not say what the kernel shows: {log}"
            );
            assert!(!says("refused"), "{who}: {log}");
        } else {
            assert_eq!(leader.0, libc::SCHED_OTHER as u32, "{who}");
            assert!(says("real-time setting refused"), "{who}: {log}");
        }
    }
}
