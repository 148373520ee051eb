//! The runtime directory is pruned: a deployment whose nodes are all dead and that nobody has
//! touched for the idle time goes (directory, token, shared memory); a live one keeps
//! everything, and so does one touched recently; what is not a deployment of ours is not
//! touched. One test in its own binary: it points the whole process (and its children) at a
//! runtime directory of its own.

use e2e::*;
use std::os::unix::fs::PermissionsExt;
use std::path::Path;
use std::process::Command;
use std::time::Duration;

const SECS: fn(u64) -> Duration = Duration::from_secs;
/// `transport::deployment::RUNTIME_DIR_ENV` (this crate does not depend on transport).
const RUNTIME_DIR_ENV: &str = "RAMP_RUNTIME_DIR";

fn paths_of(dep: &str) -> String {
    let o = run(
        "monitor paths",
        Command::new(bin("monitor")).args(["paths", "--write-config", "--deployment", dep]),
        SECS(20),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout)
        .lines()
        .find_map(|l| l.strip_prefix("prefix ").map(String::from))
        .expect("a prefix line")
}

/// Sets every file and directory under `dir` two hours back. A live deployment writes its
/// files by rename (a `.token.<pid>.<tag>` that is gone a moment later): `touch -c` passes over
/// a file that vanished between `find` listing it and `touch` reaching it.
fn age(dir: &Path) {
    let o = Command::new("find")
        .arg(dir)
        .args(["-exec", "touch", "-c", "-h", "-d", "2 hours ago", "{}", "+"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

fn prune(idle_s: u64) -> String {
    let o = run(
        "monitor paths --prune",
        Command::new(bin("monitor")).args(["paths", "--prune", "--idle-s", &idle_s.to_string()]),
        SECS(30),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

#[test]
fn idle_deployments_are_pruned_and_live_ones_keep_everything() {
    let dir = tmp("prune");
    let home = dir.join("home");
    std::fs::create_dir(&home).unwrap();
    std::fs::set_permissions(&home, std::fs::Permissions::from_mode(0o700)).unwrap();
    // SAFETY: this binary has this one test; the variable is set before any thread or child
    // that reads it.
    unsafe { std::env::set_var(RUNTIME_DIR_ENV, &home) };
    let tag = std::process::id();
    let (old, recent, live) = (
        format!("old{tag}"),
        format!("recent{tag}"),
        format!("live{tag}"),
    );
    let old_prefix = paths_of(&old);
    paths_of(&recent);
    // An hour-old deployment that a process takes up again now (a name used again): the prune
    // below keeps it, token and all (its node's files are fresh, and its token is marked in
    // use, `deployment::mark_in_use`).
    let reused = format!("reused{tag}");
    let reused_prefix = paths_of(&reused);
    // A shared-memory file of the old deployment, as a crashed process leaves one.
    let shm = format!("/dev/shm/{old_prefix}leftover");
    std::fs::write(&shm, b"x").unwrap();
    // A live deployment: a plant waiting for its controller (its node exists, it never ticks).
    let scen = plain_scenario(&dir, "live", &live, 30.0, "");
    let mut plant = spawn_plant(&scen, &["--wait-controller", "120"], SECS(150));
    wait_for_nodes(&live, 1, SECS(20), &mut plant);
    // What is not a deployment of ours by name.
    std::fs::create_dir(home.join("not a deployment")).unwrap();
    std::fs::write(home.join("notes.txt"), b"mine").unwrap();
    age(&home.join(&old));
    age(&home.join(&live));
    age(&home.join(&reused));
    // A client taking it up (it finds no plant).
    let o = Command::new(bin("plant"))
        .args(["get", "ZZ1R", "--timeout", "0.2", "--deployment", &reused])
        .output_within(20);
    assert!(!o.status.success(), "no plant answered, yet: {o:?}");
    age(&home.join("not a deployment"));

    // An hour's idleness: only the old one goes (the live plant may touch its files, so it
    // is kept as live or as recent; the next step checks the live rule alone).
    let out = prune(3600);
    assert!(out.contains(&format!("removed {old}\n")), "{out}");
    assert!(out.contains("pruned 1 deployment(s)"), "{out}");
    assert!(!home.join(&old).exists(), "{out}");
    assert!(
        !Path::new(&shm).exists(),
        "the old deployment's shared memory is left"
    );
    for d in [&recent, &live, &reused] {
        assert!(
            home.join(d).join("token").exists(),
            "{d} lost its token: {out}"
        );
    }
    assert_eq!(
        paths_of(&reused),
        reused_prefix,
        "the reused deployment's token changed"
    );
    assert!(home.join("not a deployment").is_dir() && home.join("notes.txt").is_file());
    // No idleness required: the recent and the reused one go, the live one keeps everything.
    let out = prune(0);
    assert!(out.contains(&format!("removed {recent}\n")), "{out}");
    assert!(out.contains(&format!("removed {reused}\n")), "{out}");
    assert!(
        out.contains("pruned 2 deployment(s)") && out.contains("kept 1 live, 0 touched"),
        "{out}"
    );
    assert!(!home.join(&recent).exists(), "{out}");
    assert!(
        home.join(&live).join("token").exists(),
        "the live one lost its token: {out}"
    );
    // The live plant did not notice: it still waits, and ends cleanly on SIGTERM.
    assert!(
        plant.exited().is_none(),
        "the live plant ended during the prune"
    );
    plant.signal(libc::SIGTERM);
    let p = plant.wait();
    assert!(p.status.success(), "{}", String::from_utf8_lossy(&p.stderr));
    // Ended, it goes too; what is not a deployment stays.
    let out = prune(0);
    assert!(out.contains(&format!("removed {live}\n")), "{out}");
    assert!(!home.join(&live).exists(), "{out}");
    assert!(home.join("not a deployment").is_dir() && home.join("notes.txt").is_file());
    let _ = std::fs::remove_dir_all(&dir);
}
