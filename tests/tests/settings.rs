//! Controller settings hot-swapped while the loop runs: `controller set|get` over the
//! controller's settings service (ids, refusals, exact outcomes, exit codes 0 / 1 / 3) and the
//! scenario timeline's `controller = { … }` entries, with the switches' k in the report.
//! Counts and outcomes are asserted, never a wall-clock maximum.

use e2e::*;
use std::process::{Command, Output};
use std::time::Duration;

const SECS: fn(u64) -> Duration = Duration::from_secs;

/// The two tests run one at a time: two live loops side by side on two cores miss deadlines.
static ONE_LOOP: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn one_loop() -> std::sync::MutexGuard<'static, ()> {
    ONE_LOOP.lock().unwrap_or_else(|e| e.into_inner())
}

fn ctl(args: &[&str], dep: &str) -> Output {
    let mut a: Vec<&str> = args.to_vec();
    a.extend(["--deployment", dep]);
    run(
        "controller",
        Command::new(bin("controller")).args(&a),
        SECS(20),
    )
}

fn text(o: &Output) -> String {
    format!(
        "exit {:?}\nstdout:\n{}\nstderr:\n{}",
        o.status.code(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// The value `controller get KEY` prints.
fn get(dep: &str, key: &str) -> String {
    let o = ctl(&["get", key], dep);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    String::from_utf8_lossy(&o.stdout)
        .lines()
        .find_map(|l| l.strip_prefix(&format!("{key} = ")).map(str::to_string))
        .unwrap_or_else(|| panic!("no {key} in {}", text(&o)))
}

fn pole(dep: &str) -> f64 {
    get(dep, "gains.pole").parse().unwrap()
}

#[test]
fn controller_set_switches_live_refuses_bad_values_and_reports_exact_outcomes() {
    let _one = one_loop();
    let dir = tmp("ctlset");
    let dep = deployment("ctlset");
    let scen = plain_scenario(&dir, "c", &dep, 120.0, "initial_m = [3.0, 0.2]\n");
    let mut plant = spawn_plant(&scen, &[], SECS(150));
    let mut ctrl = spawn_controller(&scen, SECS(150));
    wait_for_k(&dep, 200, SECS(20));
    assert_eq!(get(&dep, "scheme"), "\"mf\"");

    // accepted: holds from a k the plant reaches, and the settings say so
    let o = ctl(&["set", "scheme=tdc", "gains.pole=15"], &dep);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let out = String::from_utf8_lossy(&o.stdout).to_string();
    let k: u64 = out
        .lines()
        .find_map(|l| l.strip_prefix("accepted: holds from k = "))
        .unwrap_or_else(|| panic!("{out}"))
        .parse()
        .unwrap();
    assert!(k > 200, "{out}");
    assert_eq!(get(&dep, "scheme"), "\"tdc\"");
    assert_eq!(pole(&dep), 15.0);

    // refused, with the reason, and nothing changed: a setting of another scheme, a NaN gain,
    // an unknown key, a key that is not one
    for (args, why) in [
        (vec!["set", "window_s=0.1"], "unknown field `window_s`"),
        (vec!["set", "gains.pole=nan"], "gains"),
        (vec!["set", "nope=1"], "unknown field `nope`"),
        (vec!["set", "a b=1"], "a key is"),
    ] {
        let o = ctl(&args, &dep);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {}", text(&o));
        assert!(
            String::from_utf8_lossy(&o.stderr).contains(why),
            "{args:?}: {}",
            text(&o)
        );
        assert_eq!(get(&dep, "scheme"), "\"tdc\"");
        assert_eq!(pole(&dep), 15.0);
    }
    let o = ctl(&["get", "window_s"], &dep);
    assert_eq!(o.status.code(), Some(1), "tdc has no window: {}", text(&o));

    // requests whose wait runs out (0.2 ms, shorter than the thread's 2 ms look): the outcome
    // printed is the controller's true state, never a guess
    let (mut accepted, mut refused, mut unknown, mut asked) = (0, 0, 0, 0);
    for i in 0..8 {
        let want = 14 + i;
        let bad = i % 3 == 2;
        let arg = if bad {
            "gains.pole=-1".to_string()
        } else {
            format!("gains.pole={want}")
        };
        let before = pole(&dep);
        let o = ctl(&["set", &arg, "--timeout", "0.0002"], &dep);
        let after = pole(&dep);
        if String::from_utf8_lossy(&o.stderr).contains("asked by the request's id") {
            asked += 1;
        }
        match o.status.code() {
            Some(0) => {
                accepted += 1;
                assert_eq!(after, want as f64, "printed accepted: {}", text(&o));
            }
            Some(1) => {
                refused += 1;
                assert_eq!(
                    after,
                    before,
                    "printed refused, nothing changed: {}",
                    text(&o)
                );
            }
            Some(3) => unknown += 1,
            c => panic!("exit {c:?}: {}", text(&o)),
        }
    }
    assert_eq!((accepted, refused, unknown), (6, 2, 0));
    // most answers cannot come within 0.2 ms: a client that ignored --timeout never asks
    assert!(
        asked >= 3,
        "the outcome query ran for {asked} of 8 timed-out requests"
    );

    // a stopped controller answers nothing: unknown (3), never a failure or a success
    ctrl.signal(libc::SIGSTOP);
    let o = ctl(&["set", "scheme=mf", "--timeout", "0.3"], &dep);
    ctrl.signal(libc::SIGCONT);
    assert_eq!(o.status.code(), Some(3), "{}", text(&o));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("unknown"),
        "{}",
        text(&o)
    );
    // back to the paper's scheme, as a fresh request
    let o = ctl(&["set", "scheme=mf"], &dep);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    assert_eq!(get(&dep, "scheme"), "\"mf\"");

    plant.signal(libc::SIGTERM);
    assert!(plant.wait().status.success());
    let c = ctrl.wait();
    assert!(c.status.success(), "{}", String::from_utf8_lossy(&c.stderr));
    // no controller any more: a clear error, exit 1, and nothing left behind
    let o = ctl(&["get"], &dep);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("no running controller"),
        "{}",
        text(&o)
    );
    let left = leftovers(&dep);
    assert!(left.is_empty(), "left behind: {left:?}");
}

#[test]
fn a_timeline_switches_mf_tdc_mf_live_bumplessly_and_the_report_lists_both_switches() {
    let _one = one_loop();
    let dir = tmp("ctltl");
    let dep = deployment("ctltl");
    let scen = plain_scenario(
        &dir,
        "tl",
        &dep,
        6.0,
        "initial_m = [3.0, 0.2]\n\
         [[timeline]]\nt = 2.0\ncontroller = { scheme = \"tdc\" }\n\
         [[timeline]]\nt = 4.0\ncontroller = { scheme = \"mf\" }\n",
    );
    // A run with the safe torque (20 consecutive misses) departs from the controller's
    // command. Where it does so within 300 cycles of a switch, the switch's own commands were
    // not all applied and the try cannot show them bumpless: inconclusive. Elsewhere it can
    // only add error, so the bound holding shows the switches bumpless anyway; a bound broken
    // on such a run is inconclusive too. (A clean-clone CI run on a host stalling tens of ms:
    // 1016, 2289 and 1185 misses, 4, 12 and 22 safe-torque cycles, max |e| 0.0024..0.0030.)
    // A single miss holds the last command, which does not kick the arm, so the bound is
    // checked with such misses too. Five inconclusive tries fail the test.
    let mut tries = Vec::new();
    for attempt in 1..=5 {
        let out = dir.join(format!("run{attempt}"));
        let o = spawn_monitor_run(&scen, &out, SECS(90)).wait();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let s = summary(&out);
        let (k1, k2) = assert_two_switches_reported(&s, &out);
        let misses = s["deadline_misses"]["count"].as_u64().unwrap();
        let safe = periods(&s, "safe_torque");
        let max = worst_max(&s);
        let last = format!(
            "try {attempt}: misses {misses}, safe-torque periods {safe:?}, max |e| {max}, switches at k = {k1}, {k2}"
        );
        eprintln!("{last}");
        // mf alone tracks this to about 0.0025 rad; across both switches the error stays
        // of that order (a kick of the arm would show as tenths)
        match judge_switch_try(&safe, &[k1, k2], max < 0.01) {
            Some(true) => return,
            Some(false) => panic!("{last}"),
            None => tries.push(last),
        }
    }
    panic!("five tries inconclusive: {tries:#?}");
}

/// What a live try of switches shows, given its safe-torque periods `(start_k, end_k, _)`,
/// the k of its switches and whether its bounds held: `Some(true)` that they are bumpless,
/// `Some(false)` that one is not, `None` nothing (inconclusive). The safe torque departs from
/// the controller's command: within 300 cycles after a switch the switch's own commands were
/// not all applied; elsewhere it can only add error, so bounds that hold still show the
/// switches bumpless, and bounds broken on such a try say nothing.
fn judge_switch_try(safe: &[(u64, u64, u64)], switches: &[u64], held: bool) -> Option<bool> {
    let near = |k: u64| safe.iter().any(|p| p.0 <= k + 300 && p.1 >= k);
    match (switches.iter().any(|&k| near(k)), held, safe.is_empty()) {
        (false, true, _) => Some(true),
        (false, false, true) => Some(false),
        _ => None,
    }
}

#[test]
fn a_switch_try_is_judged_only_where_the_safe_torque_left_its_commands_alone() {
    let far = [(100, 130, 11)];
    assert_eq!(judge_switch_try(&[], &[1000], true), Some(true));
    assert_eq!(judge_switch_try(&[], &[1000], false), Some(false));
    assert_eq!(judge_switch_try(&far, &[1000], true), Some(true));
    assert_eq!(judge_switch_try(&far, &[1000], false), None);
    for near in [(990, 1000, 11), (1300, 1320, 21), (900, 2000, 1101)] {
        assert_eq!(judge_switch_try(&[near], &[1000], true), None, "{near:?}");
    }
    assert_eq!(
        judge_switch_try(&[(1301, 1320, 20)], &[1000], true),
        Some(true)
    );
    assert_eq!(judge_switch_try(&far, &[2000, 115], true), None);
}

/// The two timeline switches of the mf → tdc → mf run as summary.json and report.txt give
/// them, at their k: `(k1, k2)`.
fn assert_two_switches_reported(s: &serde_json::Value, out: &std::path::Path) -> (u64, u64) {
    let changes = s["controller_changes"].as_array().unwrap().clone();
    assert_eq!(changes.len(), 2, "{}", s["controller_changes"]);
    let (k1, k2) = (
        changes[0][0].as_u64().unwrap(),
        changes[1][0].as_u64().unwrap(),
    );
    assert!(
        (1990..2100).contains(&k1) && (3990..4100).contains(&k2),
        "{k1} {k2}"
    );
    assert!(
        changes[0][2].as_str().unwrap().contains("scheme = \"tdc\""),
        "{}",
        changes[0]
    );
    assert!(
        changes[1][2].as_str().unwrap().contains("scheme = \"mf\""),
        "{}",
        changes[1]
    );
    let report = std::fs::read_to_string(out.join("report.txt")).unwrap();
    assert!(report.contains("controller changes"), "{report}");
    assert!(
        report.contains("controller { scheme = \"tdc\" } accepted"),
        "{report}"
    );
    (k1, k2)
}

/// A scenario from `scenarios/`, shortened to 2.5 s (or its own timeline and a second), on a
/// deployment of its own, with timeline entries that switch the scheme: `(t, scheme)`.
fn switching_scenario(
    dir: &std::path::Path,
    arm: &str,
    switches: &[(f64, &str)],
    dep: &str,
    name: &str,
) -> std::path::PathBuf {
    let root = repo_root();
    let mut file: toml::Table = toml::from_str(
        &std::fs::read_to_string(root.join(format!("scenarios/{arm}.toml"))).unwrap(),
    )
    .unwrap();
    let t = |e: &toml::Value| {
        e["t"]
            .as_float()
            .unwrap_or_else(|| e["t"].as_integer().unwrap() as f64)
    };
    let mut timeline = file
        .remove("timeline")
        .and_then(|t| t.as_array().cloned())
        .unwrap_or_default();
    let last = timeline.iter().map(t).fold(1.5, f64::max);
    file.insert(
        "duration_s".into(),
        toml::Value::Float(2.5f64.max(last + 1.0)),
    );
    file.insert("deployment".into(), toml::Value::String(dep.into()));
    let plant = file["plant"].as_table_mut().unwrap();
    if let Some(toml::Value::String(m)) = plant.get("model").cloned() {
        if m != "planar2" {
            let abs = root.join("scenarios").join(m);
            plant.insert(
                "model".into(),
                toml::Value::String(abs.display().to_string()),
            );
        }
    }
    for (at, scheme) in switches {
        timeline.push(
            toml::from_str(&format!(
                "t = {at:?}\ncontroller = {{ scheme = \"{scheme}\" }}"
            ))
            .unwrap(),
        );
    }
    timeline.sort_by(|a, b| t(a).total_cmp(&t(b)));
    file.insert("timeline".into(), toml::Value::Array(timeline));
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, toml::to_string(&file).unwrap()).unwrap();
    path
}

fn worst_max(s: &serde_json::Value) -> f64 {
    s["tracking"]["overall"]["max"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .fold(0.0, f64::max)
}

/// `monitor sim` of `scen` into `out`: its summary.
fn lockstep(scen: &std::path::Path, out: &std::path::Path) -> serde_json::Value {
    let sim = Command::new(bin("monitor"))
        .args(["sim", "--no-plots"])
        .arg(scen)
        .arg("--out")
        .arg(out)
        .output_within(300);
    assert!(sim.status.success(), "{}", text(&sim));
    summary(out)
}

#[test]
fn switches_to_tdc_and_adrc_and_back_run_live_as_in_lockstep_on_two_arms() {
    // The contract of a switch: it starts from the M̄ in force (found by commissioning, no
    // initial_m given) and stays within 0.05 rad with at most 20 saturated cycles, in the
    // lockstep at t = 1 s and 1.5 s and live. A live switch holds from the k the controller
    // acknowledges (a few cycles after t): the lockstep that follows the live run must
    // compute exactly its rows.
    let _one = one_loop();
    let dir = tmp("ctlsw");
    for arm in ["paper-payload-noisefree", "published-ur10"] {
        for via in ["tdc", "adrc"] {
            let case = format!("{arm}-{via}");
            let dep = format!("sw{}{}", std::process::id(), &via[..1]);
            let planned = [(1.0, via), (1.5, "mf")];
            let scen = switching_scenario(&dir, arm, &planned, &dep, &case);
            let s = lockstep(&scen, &dir.join(format!("{case}-sim")));
            let (max, sat) = (
                worst_max(&s),
                s["events"]["saturated"]["cycles"].as_u64().unwrap(),
            );
            eprintln!("{case}: lockstep at 1 s / 1.5 s: max |e| {max:.5}, {sat} saturated");
            assert!(
                max < 0.05 && sat <= 20,
                "{case}: {max} rad, {sat} saturated"
            );
            assert_eq!(s["controller_changes"].as_array().unwrap().len(), 2);
            // A live switch holds from the k the controller acknowledged: the lockstep that
            // follows the live run (its switches and payload changes at their k, its misses)
            // computes every row of it. The bounds are the switch's, so a run whose stall
            // brought the safe torque is retried for them (and fails if none comes).
            let mut tries = Vec::new();
            let mut done = false;
            for attempt in 0..4 {
                let live_dir = dir.join(format!("{case}-live{attempt}"));
                let o = spawn_monitor_run(&scen, &live_dir, SECS(120)).wait();
                assert!(o.status.success(), "{}", text(&o));
                let live = summary(&live_dir);
                let (lmax, lsat) = (
                    worst_max(&live),
                    live["events"]["saturated"]["cycles"].as_u64().unwrap(),
                );
                let changes = live["controller_changes"].as_array().unwrap();
                assert_eq!(changes.len(), 2, "{}", live["controller_changes"]);
                let ks: Vec<u64> = changes.iter().map(|c| c[0].as_u64().unwrap()).collect();
                assert!(
                    (996..1250).contains(&ks[0]) && (1496..1750).contains(&ks[1]),
                    "{case}: switches acknowledged at {ks:?}"
                );
                let followed = dir.join(format!("{case}-as-run{attempt}"));
                e2e::sim_as_run(&scen, &live_dir, &followed);
                let w = summary(&followed);
                let wk: Vec<u64> = w["controller_changes"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|c| c[0].as_u64().unwrap())
                    .collect();
                assert_eq!(wk, ks, "{case}: the lockstep's switches");
                let (rows, missed) = e2e::same_rows(&live_dir, &followed, &case);
                assert_eq!(lmax, worst_max(&w), "{case}");
                let safe = periods(&live, "safe_torque");
                let last = format!(
                    "{case}: live, switches at k = {ks:?}: max |e| {lmax:.5}, {lsat} saturated; \
                     all {rows} rows as run ({missed} missed, safe torque {safe:?})"
                );
                eprintln!("{last}");
                match judge_switch_try(&safe, &ks, lmax < 0.05 && lsat <= 20) {
                    Some(true) => {
                        done = true;
                        break;
                    }
                    Some(false) => panic!("{last}"),
                    None => tries.push(last),
                }
            }
            assert!(done, "{case}: every live try inconclusive: {tries:#?}");
        }
    }
}

/// `monitor replay DIR`: its exit status and stdout.
fn replay(dir: &std::path::Path) -> (bool, String) {
    let r = run(
        "monitor replay",
        Command::new(bin("monitor")).arg("replay").arg(dir),
        SECS(120),
    );
    (
        r.status.success(),
        format!(
            "{}{}",
            String::from_utf8_lossy(&r.stdout),
            String::from_utf8_lossy(&r.stderr)
        ),
    )
}

/// The count `replay: … {n} {what}` of a replay's first line.
fn replay_count(text: &str, what: &str) -> u64 {
    let line = text.lines().next().unwrap_or("");
    line.split(", ")
        .find_map(|part| {
            part.trim()
                .strip_suffix(what)?
                .split_whitespace()
                .last()?
                .parse()
                .ok()
        })
        .unwrap_or_else(|| panic!("no {what:?} in {line:?}"))
}

#[test]
fn a_run_with_scheme_switches_and_a_gain_change_replays_bit_exact_live_and_lockstep() {
    // The recording holds each settings change as the controller installed it (its k and the
    // TOML it named) and replay installs it there: every command of the run is recomputed,
    // through the switches, bit for bit. The report names each change in the same words live
    // and in lockstep.
    let _one = one_loop();
    let dir = tmp("ctlreplay");
    let dep = deployment("ctlreplay");
    let scen = plain_scenario(
        &dir,
        "replayed",
        &dep,
        3.5,
        "[[timeline]]\nt = 1.0\ncontroller = { scheme = \"tdc\" }\n\
         [[timeline]]\nt = 2.0\ncontroller = { scheme = \"mf\", gains = { pole = 15.0 } }\n\
         [[timeline]]\nt = 2.8\ncontroller = { gains = { pole = 25.0 } }\n",
    );
    let sim_dir = dir.join("sim");
    let o = Command::new(bin("monitor"))
        .args(["sim", "--no-plots", "--record"])
        .arg(&scen)
        .arg("--out")
        .arg(&sim_dir)
        .output_within(300);
    assert!(o.status.success(), "{}", text(&o));
    let (ok, out) = replay(&sim_dir);
    assert!(ok, "{out}");
    assert!(out.contains("replay: identical"), "{out}");
    assert_eq!(replay_count(&out, "commands compared"), 3500, "{out}");
    assert_eq!(replay_count(&out, "settings changes"), 3, "{out}");
    let words = |d: &std::path::Path| -> Vec<String> {
        summary(d)["controller_changes"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| c[2].as_str().unwrap().to_string())
            .collect()
    };
    let want = words(&sim_dir);
    assert_eq!(
        want,
        [
            "scheme = \"tdc\"",
            "gains.pole = 15.0; scheme = \"mf\"",
            "gains.pole = 25.0"
        ]
    );
    // Every answered cycle is compared bit for bit; a run the host stalled so that over 350
    // of its 3500 cycles (10 %) went unanswered compares too little of it: inconclusive, run
    // again; five such fail the test. (A clean-clone CI run on a host waking 36 ms late
    // answered 3338, and this host has spells of several 10 ms stalls a second.)
    let mut noisy = Vec::new();
    let (live_dir, out) = loop {
        let live_dir = dir.join(format!("live{}", noisy.len()));
        let o = spawn_monitor_run(&scen, &live_dir, SECS(90)).wait();
        assert!(o.status.success(), "{}", text(&o));
        assert_eq!(words(&live_dir), want, "the same words live");
        let (ok, out) = replay(&live_dir);
        assert!(ok, "{out}");
        assert!(out.contains("replay: identical"), "{out}");
        assert_eq!(replay_count(&out, "settings changes"), 3, "{out}");
        let answered = replay_count(&out, "answered cycles");
        if answered >= 3150 {
            break (live_dir, out);
        }
        assert!(
            noisy.len() < 4,
            "five runs with under 3150 answered cycles: {noisy:?}, then {answered}: {out}"
        );
        eprintln!(
            "try {}: {answered} answered cycles, inconclusive; again",
            noisy.len() + 1
        );
        noisy.push(answered);
    };
    // every answered cycle whose command the monitor recorded is compared
    let rec = monitor::recording::Recording::open(&live_dir.join("recording.mcap")).unwrap();
    assert_eq!(
        replay_count(&out, "commands compared"),
        rec.commands.len() as u64,
        "{out}"
    );
    assert_eq!(rec.settings_changes.len(), 3);
    let left = leftovers(&dep);
    assert!(left.is_empty(), "left behind: {left:?}");
}
