//! What happens when a launch is not what it should be, end to end: real-time settings the machine
//! refuses, and a plant and a controller started for different joint counts. The real binaries
//! and shared memory; counts and messages are asserted, never a wall-clock maximum.

use e2e::{
    deployment, plain_scenario, repo_root, scenario, signal_rows, spawn_controller,
    spawn_monitor_run, spawn_plant, summary, tmp,
};
use std::time::Duration;

const SECS: fn(u64) -> Duration = Duration::from_secs;

/// A setting the kernel refuses (a CPU this machine does not have) is printed, naming the
/// setting and the cause, and skipped: the run goes on without it and completes.
#[test]
fn a_refused_real_time_setting_is_printed_and_the_run_goes_on_without_it() {
    let dir = tmp("rtrefused");
    let dep = deployment("rtref");
    let cpus = std::thread::available_parallelism().unwrap().get();
    let (pc, cc) = (cpus + 500, cpus + 501);
    let scen = plain_scenario(
        &dir,
        "r",
        &dep,
        1.0,
        &format!("[rt.plant]\ncpu = {pc}\n[rt.controller]\ncpu = {cc}\n"),
    );
    let out = dir.join("run");
    let o = spawn_monitor_run(&scen, &out, SECS(60)).wait();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for (who, cpu) in [("plant", pc), ("controller", cc)] {
        let log = std::fs::read_to_string(out.join(format!("{who}.log"))).unwrap();
        let line = format!(
            "{who}: real-time setting refused, going on without it: cpu {cpu}: no such CPU"
        );
        assert_eq!(log.matches(&line).count(), 1, "{who}.log: {log}");
        // and the process then says what it runs with: any CPU
        assert!(log.contains("cpu=any"), "{who}.log: {log}");
    }
    let s = summary(&out);
    assert_eq!(s["cycles"].as_u64(), Some(1000), "{s}");
    assert!(s["failure"].is_null(), "{}", s["failure"]);
    assert_eq!(signal_rows(&out).len(), 1000);
}

/// A 7-joint plant and a 2-joint controller in one deployment: the controller refuses the first
/// sample, naming both counts, and exits 1 without sending a command; the plant keeps its
/// rhythm on the safe torque and ends its run.
#[test]
fn a_plant_and_a_controller_of_different_joint_counts_refuse_to_drive_each_other() {
    let dir = tmp("joints");
    let dep = deployment("joints");
    let root = repo_root();
    let panda = std::fs::read_to_string(root.join("scenarios/panda-payload-noisefree.toml"))
        .unwrap()
        .replace(
            "model = \"../models/panda.urdf\"",
            &format!(
                "model = {:?}",
                root.join("models/panda.urdf").display().to_string()
            ),
        )
        .replace(
            "duration_s = 8.0",
            &format!("duration_s = 1.5\ndeployment = \"{dep}\""),
        )
        .replace("t = 4.0", "t = 1.0");
    assert!(panda.contains(&dep) && panda.contains("t = 1.0"), "{panda}");
    let plant_scen = scenario(&dir, "panda", &panda);
    let ctrl_scen = plain_scenario(&dir, "two", &dep, 1.5, "");
    let mut plant = spawn_plant(&plant_scen, &["--wait-controller", "20"], SECS(60));
    let mut ctrl = spawn_controller(&ctrl_scen, SECS(60));
    let c = ctrl.wait();
    let cerr = String::from_utf8_lossy(&c.stderr).to_string();
    assert_eq!(c.status.code(), Some(1), "{cerr}");
    assert!(
        cerr.contains("message for 7 joints, this process drives 2")
            && cerr.contains("refusing to drive it"),
        "{cerr}"
    );
    let p = plant.wait();
    let perr = String::from_utf8_lossy(&p.stderr).to_string();
    assert!(p.status.success(), "{perr}");
    // 1500 cycles, every one without a command: the safe torque throughout.
    let misses: u64 = perr
        .split("plant: stopped after 1500 cycles: ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("{perr}"));
    assert_eq!(misses, 1500, "no command may have been taken: {perr}");
}

/// `monitor ARGS…`, stdout and stderr piped, killed (and the test failed) past a minute.
fn monitor(what: &str, args: &[&std::ffi::OsStr]) -> std::process::Output {
    e2e::Guarded::spawn(
        what,
        std::process::Command::new(e2e::bin("monitor"))
            .args(args)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped()),
        SECS(60),
    )
    .wait()
}

/// `monitor sim --no-plots --out OUT SCENARIO`, as [`monitor`] runs it.
fn monitor_sim(out: &std::path::Path, scen: &std::path::Path) -> std::process::Output {
    monitor(
        "monitor sim",
        &[
            "sim".as_ref(),
            "--no-plots".as_ref(),
            "--out".as_ref(),
            out.as_os_str(),
            scen.as_os_str(),
        ],
    )
}

/// urdf-rs's sample robot (undamped, no effort limits): `monitor scenario` writes a scenario
/// for it and `monitor sim` runs it to the end. The plant's substep choice once never returned
/// on this arm (the Schur iteration of its Jacobian had no limit), so both commands hung at
/// 100 % CPU; each now has a minute, and the run must have all its cycles.
#[test]
fn urdf_rs_sample_robot_gets_a_scenario_and_a_lockstep_run_that_end() {
    let dir = tmp("urdfsample");
    let model = repo_root().join("tests/data/urdf-rs-sample.urdf");
    let scen = dir.join("sample.toml");
    let o = monitor(
        "monitor scenario",
        &[
            "scenario",
            "--armature",
            "0.1",
            "--duration",
            "2",
            "--model",
        ]
        .map(std::ffi::OsStr::new)
        .iter()
        .copied()
        .chain([model.as_os_str(), "--out".as_ref(), scen.as_os_str()])
        .collect::<Vec<_>>(),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = dir.join("sim");
    let o = monitor_sim(&out, &scen);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rows = signal_rows(&out);
    assert_eq!(rows.len(), 2000);
    let s = summary(&out);
    assert_eq!(s["cycles"].as_u64(), Some(2000), "{s}");
    assert_eq!(s["tracking"]["diverged"].as_bool(), Some(false), "{s}");
}

/// signals.csv that cannot be written (it is /dev/full: every write fails with ENOSPC):
/// `monitor sim` runs to the end without blocking on its CSV thread, then exits non-zero
/// naming signals.csv, and writes no report as if the run had been recorded.
#[test]
fn a_signals_csv_that_cannot_be_written_fails_monitor_sim_after_the_run_without_hanging() {
    let dir = tmp("csvfull");
    let out = dir.join("sim");
    std::fs::create_dir_all(&out).unwrap();
    std::os::unix::fs::symlink("/dev/full", out.join("signals.csv")).unwrap();
    let scen = repo_root().join("scenarios/paper-nominal-noisefree.toml");
    let o = monitor_sim(&out, &scen);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("writing signals.csv"), "{err}");
    assert!(!out.join("summary.json").exists(), "{err}");
}
