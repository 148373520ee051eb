//! Other languages join a live deployment: the Python client on the official iceoryx2
//! package observes a launched run without disturbing it, decodes what the run's own report
//! holds, and does not make `monitor run` refuse while it is alive.
//!
//! The client needs its virtual environment (`clients/python/setup.sh`, which `.ci/run` runs);
//! without it these tests fail with that instruction, they never pass unchecked.

use e2e::*;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

const SECS: fn(u64) -> Duration = Duration::from_secs;

fn root() -> PathBuf {
    repo_root()
}

fn python() -> PathBuf {
    venv_python()
}

fn watcher(dep: &str, secs: f64, dump: &Path) -> Guarded {
    Guarded::spawn(
        "watch.py",
        Command::new(python())
            .arg(root().join("clients/python/watch.py"))
            .args([
                "--deployment",
                dep,
                "--duration",
                &secs.to_string(),
                "--json",
                "--wait",
                "30",
            ])
            .arg("--dump")
            .arg(dump)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped()),
        SECS(90),
    )
}

#[test]
fn the_python_client_sees_every_cycle_of_a_launched_run_as_the_report_does() {
    // The watcher opens the deployment's services once the controller has created its own,
    // which starts the loop: it joins a running loop, and Python's start-up on a loaded host
    // can make that late (a loaded repeat round: from k = 1882, 2118 samples). A try whose
    // watcher began after k = 1000 cannot show that it sees every cycle: inconclusive.
    until_conclusive(3, python_watch_once);
}

fn python_watch_once(attempt: u32) -> Result<(), String> {
    let dir = tmp(&format!("py{attempt}"));
    let dep = deployment(&format!("py{attempt}"));
    let scen = plain_scenario(&dir, "py", &dep, 4.0, "");
    let out = dir.join("run");
    let dump = dir.join("dump.jsonl");
    // The binaries built before the watcher's 30 s wait starts (bin() builds them when stale:
    // that once took longer than the wait).
    let _ = bin("monitor");
    // The watcher first (it waits for the deployment), then the run: it must not refuse.
    let mut w = watcher(&dep, 30.0, &dump);
    let m = spawn_monitor_run(&scen, &out, SECS(90)).wait();
    assert!(
        m.status.success(),
        "monitor run: {}",
        String::from_utf8_lossy(&m.stderr)
    );
    let w = w.wait();
    let stdout = String::from_utf8_lossy(&w.stdout);
    assert!(
        w.status.success(),
        "watch.py: {stdout}{}",
        String::from_utf8_lossy(&w.stderr)
    );
    let j: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    let n = |k: &str| j[k].as_u64().unwrap_or_else(|| panic!("{k} in {j}"));
    if n("first_k") > 1000 {
        return Err(format!("the watcher began at k = {}: {j}", n("first_k")));
    }
    // 4 s at 1 kHz: the watcher joins while the services are being created, so it may miss the
    // first cycles, never the middle ones.
    assert!(n("samples") >= 2500, "{j}");
    assert_eq!(n("gaps"), 0, "{j}");
    assert_eq!(n("last_k"), 3999, "{j}");
    assert!(n("truth") >= 2500 && n("telemetry") >= 2400, "{j}");
    // Decoded values equal the report's signals.csv on the same cycles (printed to 9 decimals).
    let rows = signal_rows(&out);
    let mut compared = 0;
    for l in std::fs::read_to_string(&dump).unwrap().lines() {
        let v: serde_json::Value = serde_json::from_str(l).unwrap();
        let k = v["k"].as_u64().unwrap() as usize;
        let (key, col) = if v["stream"] == "truth" {
            ("q", 1)
        } else {
            ("q_ref", 3)
        };
        for jnt in 0..2 {
            let py = v[key][jnt].as_f64().unwrap();
            let csv: f64 = rows[k][col + jnt].parse().unwrap();
            assert!(
                (py - csv).abs() <= 1e-9,
                "k = {k} {key}{}: python {py} csv {csv}",
                jnt + 1
            );
        }
        compared += 1;
    }
    assert!(compared >= 4900, "{compared} messages compared");
    Ok(())
}

#[test]
fn the_deployment_writes_an_iceoryx2_config_file_that_other_tools_load() {
    let dir = tmp("cfgfile");
    let dep = deployment("cfgfile");
    let scen = plain_scenario(&dir, "c", &dep, 1.0, "");
    let m = spawn_monitor_run(&scen, &dir.join("run"), SECS(60)).wait();
    assert!(m.status.success(), "{}", String::from_utf8_lossy(&m.stderr));
    // While the deployment is idle its files are gone, the config file with them; a plant that
    // starts writes it again (checked through the Python package's own loader).
    let paths = || {
        let o = Command::new(bin("monitor"))
            .args(["paths", "--deployment", &dep])
            .output_within(30);
        let text = String::from_utf8_lossy(&o.stdout).to_string();
        let cfg = text
            .lines()
            .find_map(|l| l.strip_prefix("config "))
            .unwrap_or_else(|| panic!("no config line in {text}"))
            .to_string();
        (text, cfg)
    };
    let (_, idle_cfg) = paths();
    assert!(
        !Path::new(&idle_cfg).exists(),
        "{idle_cfg} is there while the deployment is idle"
    );
    let mut p = spawn_plant(&scen, &["--duration", "3"], SECS(30));
    let (text, cfg) = paths();
    assert_eq!(cfg, idle_cfg);
    let mut ok = false;
    for _ in 0..100 {
        if Path::new(&cfg).exists() {
            ok = true;
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    assert!(ok, "{cfg} never appeared");
    let o = Command::new(python())
        .args([
            "-c",
            "import sys, iceoryx2 as iox2; c = iox2.config.from_file(iox2.FilePath.new(sys.argv[1])); \
             g = c.global_cfg; print(g.prefix, g.root_path)",
        ])
        .arg(&cfg)
        .output_within(30);
    let got = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(
        o.status.success(),
        "{got}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let prefix = text
        .lines()
        .find_map(|l| l.strip_prefix("prefix "))
        .unwrap();
    let root_dir = text.lines().find_map(|l| l.strip_prefix("root ")).unwrap();
    assert!(
        got.contains(prefix) && got.contains(root_dir),
        "{got} vs {text}"
    );
    p.signal(libc::SIGTERM);
    assert!(p.wait().status.success());
    // The plant was the deployment's last process: its config file went with it.
    assert!(!Path::new(&cfg).exists(), "{cfg} outlived the deployment");
}
