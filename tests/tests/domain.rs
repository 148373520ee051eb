//! `--iox2-config FILE`: every command joins the iceoryx2 domain of a config file
//! instead of the deployment's private one, so a tool that only knows the file (a zenoh tunnel's
//! mirror, `iox2`, the Python client) and the project's processes meet in one domain. The file
//! and its root are held to the deployment's rules: ours, private, never followed through a link.

use e2e::*;
use hdrhistogram::Histogram;
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

const SECS: fn(u64) -> Duration = Duration::from_secs;

/// A domain file in `dir`: root `dir/root/` (not created), an unguessable-enough prefix.
fn domain_file(dir: &Path, tag: &str) -> (PathBuf, PathBuf, String) {
    let root = dir.join("root");
    let prefix = format!("ramptest_{tag}{}_", std::process::id());
    let f = dir.join("domain.toml");
    std::fs::write(
        &f,
        format!(
            "[global]\nroot-path = \"{}/\"\nprefix = \"{prefix}\"\n",
            root.display()
        ),
    )
    .unwrap();
    std::fs::set_permissions(&f, std::fs::Permissions::from_mode(0o600)).unwrap();
    (f, root, prefix)
}

fn monitor(args: &[&str], file: &Path) -> std::process::Output {
    run(
        "monitor",
        Command::new(bin("monitor"))
            .args(args)
            .arg("--iox2-config")
            .arg(file),
        SECS(30),
    )
}

#[test]
fn a_launched_run_and_an_attach_meet_in_the_domain_of_a_config_file() {
    let _rt = rt_exclusive();
    let dir = tmp("dom");
    let dep = deployment("dom");
    let (file, root, prefix) = domain_file(&dir, "dom");
    let o = monitor(&["paths", "--deployment", &dep], &file);
    let paths = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(o.status.success(), "{paths}");
    assert!(
        paths.contains(&format!("root {}/", root.display()))
            && paths.contains(&format!("prefix {prefix}"))
            && paths.contains(&format!("config {}", file.display())),
        "{paths}"
    );
    let home = PathBuf::from(
        paths
            .lines()
            .find_map(|l| l.strip_prefix("home "))
            .expect("home line"),
    );
    let scen = plain_scenario(&dir, "d", &dep, 3.0, "");
    let attach_out = dir.join("attach");
    let mut attach = Guarded::spawn(
        "monitor attach",
        Command::new(bin("monitor"))
            .args(["attach", "--no-plots", "--deployment", &dep, "--out"])
            .arg(&attach_out)
            .arg("--iox2-config")
            .arg(&file)
            .stdout(Stdio::null())
            .stderr(Stdio::piped()),
        SECS(90),
    );
    let run_out = dir.join("run");
    let mut launched = Guarded::spawn(
        "monitor run",
        Command::new(bin("monitor"))
            .args(["run", "--no-plots"])
            .arg(&scen)
            .arg("--out")
            .arg(&run_out)
            .arg("--iox2-config")
            .arg(&file)
            .stdout(Stdio::null())
            .stderr(Stdio::piped()),
        SECS(90),
    );
    let r = launched.wait();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let a = attach.wait();
    assert!(a.status.success(), "{}", String::from_utf8_lossy(&a.stderr));
    // The loop ran in the file's domain: its report has every cycle, and so has the attach,
    // which could only see the loop there.
    assert_eq!(summary(&run_out)["cycles"], 3000);
    assert_eq!(signal_rows(&run_out).len(), 3000);
    let seen = signal_rows(&attach_out).len();
    assert!(
        seen >= 2970,
        "the attach in the same domain saw {seen} of 3000 cycles"
    );
    // Nothing was made in the private home, nothing is left in the domain, the file stays.
    assert!(
        !home.join(&dep).exists(),
        "{} was created",
        home.join(&dep).display()
    );
    let left = leftovers_in(&root, &prefix);
    assert!(left.is_empty(), "left behind: {left:?}");
    assert!(
        file.exists(),
        "the domain file is the user's: never removed"
    );
    let mode = std::fs::metadata(&root).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode, 0o700, "the root was created private");
}

#[test]
fn a_domain_file_others_can_write_a_link_or_a_shared_root_is_refused() {
    let dir = tmp("domrefuse");
    let dep = deployment("domrefuse");
    let (file, root, _) = domain_file(&dir, "ref");
    let refused = |f: &Path, why: &str| {
        let o = monitor(&["paths", "--deployment", &dep], f);
        let err = String::from_utf8_lossy(&o.stderr).to_string();
        assert_eq!(o.status.code(), Some(1), "{why}: {err}");
        assert!(err.contains("--iox2-config"), "{why}: {err}");
        err
    };
    // writable by the group
    std::fs::set_permissions(&file, std::fs::Permissions::from_mode(0o620)).unwrap();
    let err = refused(&file, "group-writable file");
    assert!(err.contains("refusing"), "{err}");
    std::fs::set_permissions(&file, std::fs::Permissions::from_mode(0o600)).unwrap();
    // a link to a good file
    let link = dir.join("link.toml");
    std::os::unix::fs::symlink(&file, &link).unwrap();
    refused(&link, "symbolic link");
    // a root that others can enter
    std::fs::create_dir(&root).unwrap();
    std::fs::set_permissions(&root, std::fs::Permissions::from_mode(0o755)).unwrap();
    refused(&file, "shared root");
    std::fs::set_permissions(&root, std::fs::Permissions::from_mode(0o700)).unwrap();
    // not a config
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "[global]\nroot-path = 7\n").unwrap();
    std::fs::set_permissions(&bad, std::fs::Permissions::from_mode(0o600)).unwrap();
    refused(&bad, "malformed");
    // and the good file works
    let o = monitor(&["paths", "--deployment", &dep], &file);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// The zenoh tunnel binary: `$RAMP_TUNNEL`, else where `clients/tunnel/install.sh` keeps it
/// (`$RAMP_TUNNEL_ROOT`, default ~/.cache/ramp/tunnel), else `iox2-link-tunnel-zenoh` on PATH.
/// `.ci/run` runs install.sh; without the tunnel this test fails with that instruction, it
/// never passes unchecked.
fn tunnel_binary() -> PathBuf {
    if let Some(p) = std::env::var_os("RAMP_TUNNEL") {
        return PathBuf::from(p);
    }
    let cached = std::env::var_os("RAMP_TUNNEL_ROOT")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| Path::new(&h).join(".cache/ramp/tunnel")))
        .map(|r| r.join("bin/iox2-link-tunnel-zenoh"));
    let on_path = std::env::var_os("PATH").and_then(|path| {
        std::env::split_paths(&path)
            .map(|d| d.join("iox2-link-tunnel-zenoh"))
            .find(|p| p.exists())
    });
    cached.filter(|p| p.exists()).or(on_path).expect(
        "iox2-link-tunnel-zenoh not found: run clients/tunnel/install.sh (as .ci/run does), or set RAMP_TUNNEL",
    )
}

fn metric(summary: &serde_json::Value, name: &str) -> serde_json::Value {
    summary["metrics"]
        .as_array()
        .unwrap()
        .iter()
        .find(|m| m["name"] == name)
        .cloned()
        .unwrap_or_else(|| panic!("no metric {name}"))
}

#[test]
fn a_monitor_in_another_domain_watches_the_loop_through_two_zenoh_tunnels_four_times_in_a_row() {
    // Alone in this binary: a loop or two tunnels starting beside it on two cores starve the
    // tunnels, and zenoh drops what it cannot send (CI: 98.5 % carried while another test's
    // loop ran; alone, 5 of 5 runs complete).
    let _rt = rt_exclusive();
    // Four watches in a row, each with tunnels of its own: each one complete (≥ 95 % of the
    // cycles from the first it saw), each with identical latencies where both sides saw a
    // whole second.
    let mut identical = 0;
    for round in 1..=4 {
        let (carried, same) = watch_through_two_tunnels(round);
        eprintln!("watch {round}: {carried:.1} % carried, {same} identical seconds");
        identical += same;
    }
    // (a 4 s loop seen from k < 1000 has two or three whole seconds; one watch may lose a
    // cycle in one of them, not all four in most of them)
    assert!(
        identical >= 6,
        "{identical} identical seconds in four watches"
    );
}

/// One watch of a 4 s loop from another domain through a pair of tunnels: (the percentage of
/// the local monitor's complete cycles the remote one saw, from its first; the seconds with
/// identical latency histograms on both sides).
fn watch_through_two_tunnels(round: u32) -> (f64, usize) {
    let tunnel = tunnel_binary();
    let dir = tmp(&format!("zenoh{round}"));
    let dep = deployment(&format!("zen{round}x"));
    let endpoint = format!(
        "tcp/127.0.0.1:{}",
        20000 + (std::process::id() * 4 + round) % 20000
    );
    let script = Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .join("clients/tunnel/ramp-tunnel");
    let remote = dir.join("remote");
    let start_tunnel = |args: &[&str]| {
        Guarded::spawn(
            "ramp-tunnel",
            Command::new(&script)
                .args(args)
                .env("RAMP_TUNNEL", &tunnel)
                .env("RAMP_BIN", bin_dir())
                .stdout(Stdio::null())
                .stderr(Stdio::piped()),
            SECS(120),
        )
    };
    // The loop's side (its own private domain) and the watcher's (a domain of its own, as
    // another host would have), connected over loopback.
    let mut t_loop = start_tunnel(&["loop", &dep, &endpoint]);
    let remote_s = remote.display().to_string();
    let mut t_remote = start_tunnel(&["remote", &dep, &endpoint, &remote_s]);
    let cfg = remote.join("iceoryx2.toml");
    let until = std::time::Instant::now() + SECS(20);
    while !cfg.exists() {
        if let Some(e) = t_remote.exited() {
            panic!("{e}");
        }
        assert!(
            std::time::Instant::now() < until,
            "{} never appeared",
            cfg.display()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let att_out = dir.join("attach");
    let mut attach = Guarded::spawn(
        "monitor attach (remote domain)",
        Command::new(bin("monitor"))
            .args(["attach", "--no-plots", "--deployment", &dep, "--out"])
            .arg(&att_out)
            .arg("--iox2-config")
            .arg(&cfg)
            .stdout(Stdio::null())
            .stderr(Stdio::piped()),
        SECS(120),
    );
    let scen = plain_scenario(&dir, "z", &dep, 4.0, "");
    let run_out = dir.join("run");
    let r = spawn_monitor_run(&scen, &run_out, SECS(90)).wait();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let a = attach.wait();
    let a_err = String::from_utf8_lossy(&a.stderr).to_string();
    assert!(a.status.success(), "{a_err}");
    for t in [&mut t_loop, &mut t_remote] {
        assert!(t.exited().is_none(), "a tunnel ended early");
        // (it ends on SIGTERM; SIGINT it leaves to a terminal's Ctrl-C)
        t.signal(libc::SIGTERM);
        t.wait();
    }
    // The remote monitor saw the loop's cycles, complete, and computed the same latencies
    // from the loop host's timestamps.
    let (local, far) = (summary(&run_out), summary(&att_out));
    assert_eq!(local["cycles"], 4000);
    // Cycles with telemetry (complete), by k.
    let complete = |d: &Path| -> Vec<u64> {
        let rows = signal_rows(d);
        let cols = signal_header(d);
        let qi = cols.iter().position(|c| c == "q1_ref").unwrap();
        let ki = cols.iter().position(|c| c == "k").unwrap();
        rows.iter()
            .filter(|r| r[qi] != "NaN")
            .map(|r| r[ki].parse().unwrap())
            .collect()
    };
    let (ks_local, ks_far) = (complete(&run_out), complete(&att_out));
    // The tunnel mirrors a service once it has discovered it: the loop's first cycles can
    // pass before the truth stream is mirrored (a launch that starts the controller as soon
    // as the plant's ports exist: about 60 cycles here). From the first cycle the remote
    // monitor saw, it must see at least 95 % of what the local one saw (alone, every watch
    // carries more than 99 %).
    let first_far = *ks_far
        .first()
        .expect("the remote monitor saw no complete cycle");
    assert!(
        first_far < 1000,
        "the tunnel carried the loop only from k = {first_far}"
    );
    let n_local = ks_local.iter().filter(|k| **k >= first_far).count();
    let n_far = ks_far.len();
    let carried = 100.0 * n_far as f64 / n_local as f64;
    assert!(
        n_far * 100 >= n_local * 95,
        "watch {round}: from k = {first_far} on the remote monitor saw {n_far} complete cycles, the local one {n_local}"
    );
    eprintln!("remote: {n_far} complete cycles from k = {first_far}; local {n_local} of those");
    // The same latencies, exactly: every second both monitors saw completely (the same count of
    // cycles) has the same sensor-to-actuator histogram in both interval logs, since both compute
    // it from the loop host's timestamps. The remote side misses the loop's first cycles, so the
    // whole-run histograms differ; the seconds after that must not.
    let (sec_local, sec_far) = (
        per_second(&run_out, "sensor_to_actuator"),
        per_second(&att_out, "sensor_to_actuator"),
    );
    let mut same = 0;
    for (sec, far_h) in &sec_far {
        let local_h = sec_local
            .get(sec)
            .unwrap_or_else(|| panic!("second {sec} is in the remote log only"));
        assert!(
            far_h.len() <= local_h.len(),
            "second {sec}: the remote monitor saw {} latencies, the local one {}",
            far_h.len(),
            local_h.len()
        );
        if far_h.len() == local_h.len() {
            assert!(
                far_h == local_h,
                "second {sec}: same {} cycles, different histograms (p50 {} vs {} ns)",
                far_h.len(),
                far_h.value_at_quantile(0.5),
                local_h.value_at_quantile(0.5)
            );
            same += 1;
        }
    }
    assert!(
        same >= 1,
        "watch {round}: only {same} seconds were seen completely on both sides: local {:?}, remote {:?}",
        sec_local
            .iter()
            .map(|(s, h)| (*s, h.len()))
            .collect::<Vec<_>>(),
        sec_far
            .iter()
            .map(|(s, h)| (*s, h.len()))
            .collect::<Vec<_>>()
    );
    eprintln!("{same} seconds with identical latency histograms on both sides");
    // And each side's summary counts what its interval log holds.
    for (sum, secs) in [(&local, &sec_local), (&far, &sec_far)] {
        let total: u64 = secs.values().map(|h| h.len()).sum();
        assert_eq!(metric(sum, "sensor_to_actuator")["count"], total);
    }
    assert!(
        std::fs::read_to_string(att_out.join("report.txt"))
            .unwrap()
            .contains("measured where"),
        "the report says which figures are measured where"
    );
    (carried, same)
}

/// A metric's interval log (`NAME.hlog`) as second → histogram.
fn per_second(dir: &Path, metric: &str) -> std::collections::BTreeMap<u64, Histogram<u64>> {
    use base64::Engine as _;
    use hdrhistogram::serialization::interval_log::{IntervalLogIterator, LogEntry};
    let log = std::fs::read(dir.join(format!("{metric}.hlog")))
        .unwrap_or_else(|e| panic!("{}: {metric}.hlog: {e}", dir.display()));
    IntervalLogIterator::new(&log)
        .filter_map(|e| match e {
            Ok(LogEntry::Interval(i)) => Some(i),
            Ok(_) => None,
            Err(e) => panic!("{}: {metric}.hlog does not parse: {e:?}", dir.display()),
        })
        .map(|i| {
            let bytes = base64::engine::general_purpose::STANDARD
                .decode(i.encoded_histogram())
                .expect("base64 histogram");
            let h: Histogram<u64> = hdrhistogram::serialization::Deserializer::new()
                .deserialize(&mut &bytes[..])
                .expect("a V2 histogram");
            (i.start_timestamp().as_secs(), h)
        })
        .collect()
}

/// `ramp-tunnel` checks its endpoint before it starts: a port already in use (`loop`) and a
/// peer that never accepts (`remote`) each end it with exit 1 and one line naming the endpoint
/// and the cause, instead of the tunnel's own error and backtrace.
#[test]
fn ramp_tunnel_names_a_busy_port_and_an_unreachable_peer_in_one_line() {
    let _rt = rt_exclusive();
    let tunnel = tunnel_binary();
    let dir = tmp("tunnelcheck");
    let script = repo_root().join("clients/tunnel/ramp-tunnel");
    let held = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let busy = format!("tcp/{}", held.local_addr().unwrap());
    // A port that was free a moment ago and is closed now: nothing listens there.
    let closed = {
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        format!("tcp/{}", l.local_addr().unwrap())
    };
    let remote = dir.join("remote").display().to_string();
    for (args, endpoint, cause) in [
        (
            vec!["loop", "tc", busy.as_str()],
            &busy,
            "cannot listen there: Address already in use",
        ),
        (
            vec!["remote", "tc", closed.as_str(), remote.as_str()],
            &closed,
            "nothing accepts a connection there within 1 s: Connection refused",
        ),
    ] {
        let o = run(
            "ramp-tunnel",
            Command::new(&script)
                .args(&args)
                .env("RAMP_TUNNEL", &tunnel)
                .env("RAMP_BIN", bin_dir())
                .env("RAMP_TUNNEL_WAIT", "1"),
            SECS(30),
        );
        let err = String::from_utf8_lossy(&o.stderr).to_string();
        assert_eq!(o.status.code(), Some(1), "{args:?}: {err}");
        let lines: Vec<&str> = err.lines().collect();
        assert_eq!(lines.len(), 1, "{args:?}: {err}");
        assert!(
            lines[0].starts_with(&format!("ramp-tunnel: {endpoint}: {cause}")),
            "{args:?}: {err}"
        );
    }
    drop(held);
}

#[test]
fn an_attach_in_another_domain_that_finds_no_plant_names_the_domain_and_the_tunnel() {
    // What a remote watcher meets when its tunnel never connected: no plant ever appears in its
    // domain. The failure names the domain it looked in and the likely cause, not an empty run.
    let dir = tmp("domnoplant");
    let dep = deployment("domnoplant");
    let (file, _root, _prefix) = domain_file(&dir, "domnoplant");
    let out = dir.join("att");
    let o = monitor(
        &[
            "attach",
            "--no-plots",
            "--wait-plant",
            "1",
            "--deployment",
            &dep,
            "--out",
            out.to_str().unwrap(),
        ],
        &file,
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains(&format!("no plant in deployment {dep:?} within 1 s"))
            && err.contains(&format!("domain of {}", file.display()))
            && err.contains("tunnel"),
        "{err}"
    );
    let report = std::fs::read_to_string(out.join("report.txt")).unwrap();
    assert!(report.contains("tunnel"), "{report}");
}
