//! Another local user (uid 65534 through `setpriv --reuid=65534 --regid=65534 --clear-groups`)
//! against a deployment run by this user (root in CI): they cannot read it, drive it, block it,
//! or make it touch files outside it (docs/design.md §10). These tests need root and setpriv; without
//! them they fail, they never pass unchecked.

use e2e::*;
use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::Duration;

const SECS: fn(u64) -> Duration = Duration::from_secs;

fn require_root_and_setpriv() {
    // SAFETY: geteuid has no failure mode.
    assert_eq!(
        unsafe { libc::geteuid() },
        0,
        "the security tests must run as root (CI does)"
    );
    assert!(
        Command::new("setpriv")
            .arg("--version")
            .output()
            .map(|o| o.status.success())
            .unwrap_or(false),
        "setpriv (util-linux) is needed to act as another user"
    );
}

/// The binaries copied where the other user can run them (the build tree may not be theirs to
/// enter).
fn public_bins(dir: &Path) -> PathBuf {
    let d = dir.join("bin");
    std::fs::create_dir_all(&d).unwrap();
    std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o755)).unwrap();
    std::fs::set_permissions(&d, std::fs::Permissions::from_mode(0o755)).unwrap();
    for b in ["plant", "monitor", "controller"] {
        let to = d.join(b);
        std::fs::copy(bin(b), &to).unwrap();
        std::fs::set_permissions(&to, std::fs::Permissions::from_mode(0o755)).unwrap();
    }
    // A MuJoCo build finds libmujoco beside the binaries first ($ORIGIN in their run path): the
    // install's copy is under root's home, which the other user cannot enter.
    if cfg!(feature = "mujoco") {
        let lib = "libmujoco.so.3.17.0";
        let from = std::fs::canonicalize(e2e::repo_root().join(".mujoco/lib").join(lib))
            .expect("clients/mujoco/install.sh has not run");
        std::fs::copy(from, d.join(lib)).unwrap();
        std::fs::set_permissions(d.join(lib), std::fs::Permissions::from_mode(0o755)).unwrap();
    }
    d
}

/// Runs `args` as uid/gid 65534 with no supplementary groups, the environment cleared of any
/// runtime-directory setting (theirs would be their own).
fn as_other(args: &[&str], limit: Duration) -> Output {
    let mut c = Command::new("setpriv");
    c.args(["--reuid=65534", "--regid=65534", "--clear-groups", "--"])
        .args(args)
        .env_remove("XDG_RUNTIME_DIR")
        .env_remove("RAMP_RUNTIME_DIR")
        .env("HOME", "/nonexistent");
    run(&format!("as nobody: {args:?}"), &mut c, limit)
}

/// A victim directory of root's: mode 1777 with three files; returns its listing and mode.
fn victim(dir: &Path) -> (PathBuf, Vec<String>) {
    let v = dir.join("victim");
    std::fs::create_dir_all(&v).unwrap();
    for f in ["a", "b", "c"] {
        std::fs::write(v.join(f), f).unwrap();
    }
    std::fs::set_permissions(&v, std::fs::Permissions::from_mode(0o1777)).unwrap();
    (v.clone(), listing(&v))
}

fn listing(v: &Path) -> Vec<String> {
    let mut l: Vec<String> = std::fs::read_dir(v)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    l.sort();
    l
}

fn mode(p: &Path) -> u32 {
    std::fs::symlink_metadata(p).unwrap().mode() & 0o7777
}

#[test]
fn another_user_cannot_read_drive_squat_or_redirect_a_running_deployment() {
    require_root_and_setpriv();
    let dir = tmp("sec");
    let bins = public_bins(&dir);
    let b = |n: &str| bins.join(n).to_string_lossy().into_owned();
    let dep = deployment("sec");
    let (vdir, vlist) = victim(&dir);

    // Before the run, the other user plants what used to work against the project: a symlink
    // at the old shared path, and 0xff management files under the old predictable prefix.
    // A trap left by an earlier run of this test that failed (owned by the other user) is
    // replaced; anything else at that path stops the test rather than skip the check.
    let old = PathBuf::from("/tmp/ramp-iox2");
    if let Ok(md) = std::fs::symlink_metadata(&old) {
        assert_eq!(
            md.uid(),
            65534,
            "{} exists and is not this test's trap (owner uid {}): remove it to run the check",
            old.display(),
            md.uid()
        );
        std::fs::remove_dir_all(&old).unwrap();
    }
    let _trap = RemoveOnDrop(old.clone());
    let o = as_other(&["mkdir", "-p", "/tmp/ramp-iox2"], SECS(5));
    assert!(o.status.success());
    let target = vdir.to_string_lossy().into_owned();
    let link = format!("/tmp/ramp-iox2/{dep}");
    assert!(as_other(&["ln", "-s", &target, &link], SECS(5))
        .status
        .success());
    let squat = format!(
        "/dev/shm/ramp_{dep}_0000000000000000000000000000000000000000_node.0_10_0.global_mgmt"
    );
    let o = as_other(&["sh", "-c", &format!("printf '\\377\\377\\377\\377\\377\\377\\377\\377\\377\\377\\377\\377\\377\\377\\377\\377' > {squat}; chmod 666 {squat}")], SECS(5));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let scen = scenario(
        &dir,
        "sec",
        &format!("duration_s = 5.0\ndeployment = \"{dep}\"\n[plant]\n[controller]\n"),
    );
    std::fs::set_permissions(&scen, std::fs::Permissions::from_mode(0o644)).unwrap();
    let out = dir.join("report");
    let mut mon = spawn_monitor_run(&scen, &out, SECS(60));
    wait_for_k(&dep, 500, SECS(20));
    let (root, prefix) = paths(&dep);
    let root_s = root.to_string_lossy().into_owned();

    // Every file and socket of the run, anywhere, has no group or other permission bits.
    let mut seen = 0;
    let mut stack = vec![root.clone()];
    while let Some(d) = stack.pop() {
        assert_eq!(mode(&d) & 0o077, 0, "{} mode {:o}", d.display(), mode(&d));
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if e.file_type().unwrap().is_dir() {
                stack.push(p);
            } else {
                seen += 1;
                assert_eq!(mode(&p) & 0o077, 0, "{} mode {:o}", p.display(), mode(&p));
            }
        }
    }
    let shm: Vec<PathBuf> = std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            p.file_name()
                .unwrap()
                .to_string_lossy()
                .starts_with(&prefix)
        })
        .collect();
    assert!(
        seen > 3 && shm.len() > 3,
        "{seen} files under {root_s}, {} segments",
        shm.len()
    );
    for p in &shm {
        assert_eq!(mode(p) & 0o077, 0, "{} mode {:o}", p.display(), mode(p));
    }
    let home_mode = mode(root.parent().unwrap());
    assert_eq!(home_mode, 0o700);

    // The other user cannot list the deployment, nor read or write one of its segments.
    assert!(
        !as_other(&["ls", &root_s], SECS(5)).status.success(),
        "listed {root_s}"
    );
    for p in shm.iter().take(4) {
        let ps = p.to_string_lossy().into_owned();
        assert!(
            !as_other(&["cat", &ps], SECS(5)).status.success(),
            "read {ps}"
        );
        let w = as_other(&["sh", "-c", &format!("printf x >> '{ps}'")], SECS(5));
        assert!(!w.status.success(), "wrote {ps}");
    }
    // …nor read or drive the plant, nor attach.
    assert!(!as_other(
        &[&b("plant"), "get", "--deployment", &dep, "--timeout", "0.5"],
        SECS(10)
    )
    .status
    .success());
    let set = as_other(
        &[
            &b("plant"),
            "set",
            "ZZ1R=6",
            "--deployment",
            &dep,
            "--timeout",
            "0.5",
        ],
        SECS(10),
    );
    assert!(!set.status.success());
    let att = as_other(
        &[
            &b("monitor"),
            "attach",
            "--no-plots",
            "--deployment",
            &dep,
            "--wait-plant",
            "1",
            "--out",
            "/tmp/ramp-e2e-nobody-attach",
        ],
        SECS(20),
    );
    assert!(
        !att.status.success(),
        "the other user attached: {}",
        String::from_utf8_lossy(&att.stdout)
    );
    // A plant of their own under the same deployment name lives in their own home: root's
    // processes never see it.
    let theirs = as_other(
        &[
            &b("plant"),
            "run",
            "--config",
            &scen.to_string_lossy(),
            "--duration",
            "1",
            "--fifo-priority",
            "0",
        ],
        SECS(20),
    );
    assert!(
        theirs.status.success(),
        "{}",
        String::from_utf8_lossy(&theirs.stderr)
    );
    let zz = run(
        "plant get",
        Command::new(bin("plant")).args(["get", "ZZ1R", "--deployment", &dep]),
        SECS(10),
    );
    assert!(
        String::from_utf8_lossy(&zz.stdout).contains("ZZ1R=3.9"),
        "root's plant changed"
    );

    let o = mon.wait();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = summary(&out);
    assert_eq!(s["cycles"].as_u64().unwrap(), 5000);
    assert!(s["events"]["restarts"].as_array().unwrap().is_empty());
    assert!(s["parameter_changes"].as_array().unwrap().is_empty());

    // Nothing outside the deployment was touched, and nothing of theirs was "repaired".
    assert_eq!(listing(&vdir), vlist);
    assert_eq!(mode(&vdir), 0o1777);
    let squat_m = std::fs::symlink_metadata(&squat).unwrap();
    assert_eq!((squat_m.uid(), squat_m.mode() & 0o777), (65534, 0o666));
    assert_eq!(std::fs::read(&squat).unwrap(), vec![0xffu8; 16]);
    let left = leftovers(&dep);
    assert!(left.is_empty(), "left behind: {left:?}");
    // The test's own traps go.
    let _ = std::fs::remove_file(&squat);
    let _ = std::fs::remove_dir_all("/tmp/ramp-65534");
}

/// Removes a directory tree when dropped: the trap goes whether the test passes or fails.
struct RemoveOnDrop(PathBuf);

impl Drop for RemoveOnDrop {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

#[test]
fn a_home_that_is_a_link_or_not_ours_is_refused_by_name_and_nothing_is_touched() {
    require_root_and_setpriv();
    let dir = tmp("sechome");
    std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o1777)).unwrap();
    let (vdir, vlist) = victim(&dir);
    let dep = deployment("sechome");
    let scen = scenario(
        &dir,
        "h",
        &format!("duration_s = 1.0\ndeployment = \"{dep}\"\n[plant]\n[controller]\n"),
    );
    // A symlink to the victim, and a real directory of the other user's (wide open).
    let link = dir.join("home-link");
    let foreign = dir.join("home-foreign");
    let ls = |a: &Path| a.to_string_lossy().into_owned();
    assert!(as_other(&["ln", "-s", &ls(&vdir), &ls(&link)], SECS(5))
        .status
        .success());
    assert!(as_other(&["mkdir", "-m", "777", &ls(&foreign)], SECS(5))
        .status
        .success());
    for (home, why) in [(&link, "symbolic link"), (&foreign, "another user")] {
        for args in [
            vec!["run", "--config", &ls(&scen)],
            vec!["get", "--deployment", &dep],
        ] {
            let o = run(
                "plant",
                Command::new(bin("plant"))
                    .args(&args)
                    .env("RAMP_RUNTIME_DIR", home),
                SECS(10),
            );
            let err = String::from_utf8_lossy(&o.stderr);
            assert!(!o.status.success(), "{args:?} under {}", home.display());
            assert!(err.contains(&ls(home)) && err.contains(why), "{err}");
            assert!(
                err.contains("nobody") || err.contains("65534"),
                "owner named: {err}"
            );
        }
    }
    assert_eq!(listing(&vdir), vlist, "the victim's files");
    assert_eq!(mode(&vdir), 0o1777, "the victim's mode");
    assert_eq!(mode(&foreign), 0o777, "their directory was not chmodded");
    assert!(
        listing(&foreign).is_empty(),
        "nothing was created in their directory"
    );
}
