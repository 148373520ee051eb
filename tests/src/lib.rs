//! Helpers of the end-to-end tests: the real binaries, children with deadlines, readiness by
//! asking the running plant (never a fixed sleep standing in for "it is up").

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::Once;
use std::time::{Duration, Instant};

/// target/<profile>, from the running test binary's path (target/<profile>/deps/…).
pub fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    exe.parent().and_then(Path::parent).unwrap().to_path_buf()
}

static BUILD: Once = Once::new();

/// The path of binary `name`, built in this profile if needed (cargo test does not build other
/// packages' binaries for an integration test).
pub fn bin(name: &str) -> PathBuf {
    BUILD.call_once(|| {
        let release = bin_dir()
            .file_name()
            .map(|n| n == "release")
            .unwrap_or(false);
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let mut c = Command::new(cargo);
        // The same packages and feature unification as `cargo test --workspace`, so after the
        // test build this is a cache hit, not a rebuild with other features.
        c.args(["build", "--workspace", "--bins", "--tests"]);
        // The README's test command builds with the MuJoCo engine; so does this.
        if cfg!(feature = "mujoco") {
            c.args(["--features", "mujoco"]);
        }
        if release {
            c.arg("--release");
        }
        assert!(c.status().unwrap().success(), "building the binaries");
    });
    bin_dir().join(name)
}

static PRUNE: Once = Once::new();

/// Whether process `pid` exists (signal 0: delivered to nobody, only checked).
fn alive(pid: i32) -> bool {
    // SAFETY: kill with signal 0 sends nothing; it only reports whether the pid exists.
    unsafe { libc::kill(pid, 0) == 0 || *libc::__errno_location() == libc::EPERM }
}

/// Removes the scratch folders of earlier test processes that no longer run and were last
/// written more than an hour ago. A suite leaves its folders behind so a failed test can be
/// read (the other test binaries of the same suite leave them alone); a later suite removes
/// them, so repeated runs do not fill the disk (the security test's copy of the binaries alone
/// is 280 MB).
fn prune_old_scratch() {
    let Ok(dir) = std::fs::read_dir(std::env::temp_dir()) else {
        return;
    };
    for e in dir.flatten() {
        let name = e.file_name().to_string_lossy().to_string();
        let pid = name
            .strip_prefix("ramp-e2e-")
            .and_then(|r| r.split('-').next())
            .and_then(|p| p.parse::<i32>().ok());
        if let Some(pid) = pid {
            let old = e
                .metadata()
                .and_then(|m| m.modified())
                .ok()
                .and_then(|t| t.elapsed().ok())
                .is_some_and(|age| age > Duration::from_secs(3600));
            if old && pid != std::process::id() as i32 && !alive(pid) {
                let _ = std::fs::remove_dir_all(e.path());
            }
        }
    }
}

/// A fresh scratch folder for one test (the first call of a test process also removes the
/// folders of earlier, finished ones).
pub fn tmp(name: &str) -> PathBuf {
    PRUNE.call_once(prune_old_scratch);
    let d = std::env::temp_dir().join(format!("ramp-e2e-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A deployment name unique to this test process and `tag`.
pub fn deployment(tag: &str) -> String {
    format!("{tag}{}", std::process::id())
}

/// A child that is killed (SIGKILL) if it outlives its deadline or the test, so a hang fails
/// the test instead of hanging CI.
pub struct Guarded {
    pub child: Option<Child>,
    pub name: String,
    deadline: Instant,
}

impl Guarded {
    pub fn spawn(name: &str, cmd: &mut Command, limit: Duration) -> Self {
        let child = cmd
            .spawn()
            .unwrap_or_else(|e| panic!("starting {name}: {e}"));
        Self {
            child: Some(child),
            name: name.to_string(),
            deadline: Instant::now() + limit,
        }
    }

    pub fn pid(&self) -> i32 {
        self.child.as_ref().unwrap().id() as i32
    }

    /// Waits for the exit, up to the deadline, draining its pipes meanwhile (a child that
    /// fills a pipe nobody reads would block forever); panics, after killing it, past the
    /// deadline.
    pub fn wait(&mut self) -> Output {
        let child = self.child.take().expect("waited once");
        let pid = child.id() as i32;
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let _ = tx.send(child.wait_with_output());
        });
        let left = self.deadline.saturating_duration_since(Instant::now());
        match rx.recv_timeout(left) {
            Ok(o) => o.unwrap(),
            Err(_) => {
                // SAFETY: signals our own child, which has not been reaped (its waiter holds it).
                unsafe { libc::kill(pid, libc::SIGKILL) };
                let o = rx.recv().unwrap().unwrap();
                panic!(
                    "{} did not end within its deadline; stderr:\n{}",
                    self.name,
                    String::from_utf8_lossy(&o.stderr)
                );
            }
        }
    }

    /// Kills the child (SIGKILL) and returns its stderr so far: the diagnosis of a test that
    /// gave up on it.
    pub fn kill_for_stderr(&mut self) -> String {
        match self.child.take() {
            Some(mut c) => {
                let _ = c.kill();
                c.wait_with_output()
                    .map(|o| String::from_utf8_lossy(&o.stderr).to_string())
                    .unwrap_or_default()
            }
            None => String::new(),
        }
    }

    /// If the child has already exited: its status and stderr (it cannot be waited on again).
    pub fn exited(&mut self) -> Option<String> {
        let c = self.child.as_mut()?;
        match c.try_wait() {
            Ok(Some(_)) => {
                let o = self.child.take().unwrap().wait_with_output().ok()?;
                Some(format!(
                    "{} exited with {}; stderr:\n{}",
                    self.name,
                    o.status,
                    String::from_utf8_lossy(&o.stderr)
                ))
            }
            _ => None,
        }
    }

    pub fn signal(&self, sig: i32) {
        // SAFETY: signals our own live child.
        unsafe { libc::kill(self.pid(), sig) };
    }
}

impl Drop for Guarded {
    fn drop(&mut self) {
        if let Some(c) = self.child.as_mut() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Runs `cmd` to its end within `limit` (killed and failed past it).
pub fn run(name: &str, cmd: &mut Command, limit: Duration) -> Output {
    cmd.stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .stdin(Stdio::null());
    Guarded::spawn(name, cmd, limit).wait()
}

/// `Command::output` with a deadline: a child that hangs fails the test instead of CI.
pub trait OutputWithin {
    fn output_within(&mut self, secs: u64) -> Output;
}

impl OutputWithin for Command {
    fn output_within(&mut self, secs: u64) -> Output {
        let name = format!("{:?}", self.get_program());
        run(&name, self, Duration::from_secs(secs))
    }
}

/// The running plant's current sample k, asked through its parameter service (`plant get`).
pub fn plant_k(dep: &str) -> Option<u64> {
    let o = Command::new(bin("plant"))
        .args(["get", "ZZ1R", "--timeout", "1", "--deployment", dep])
        .output_within(20);
    String::from_utf8_lossy(&o.stdout)
        .lines()
        .find_map(|l| l.strip_prefix("# k = "))
        .and_then(|r| r.split(',').next())
        .and_then(|n| n.trim().parse().ok())
}

/// Waits until the plant of `dep` is at k ≥ `k_min`; panics after `limit`.
pub fn wait_for_k(dep: &str, k_min: u64, limit: Duration) -> u64 {
    wait_for_k_of(dep, k_min, limit, None)
}

/// [`wait_for_k`], failing at once with its stderr if `launcher` (the process that starts the
/// plant) has exited meanwhile.
pub fn wait_for_k_of(
    dep: &str,
    k_min: u64,
    limit: Duration,
    mut launcher: Option<&mut Guarded>,
) -> u64 {
    let until = Instant::now() + limit;
    loop {
        if let Some(k) = plant_k(dep) {
            if k >= k_min {
                return k;
            }
        }
        if let Some(why) = launcher.as_mut().and_then(|g| g.exited()) {
            panic!("waiting for the plant of {dep} to reach k = {k_min}: {why}");
        }
        if Instant::now() >= until {
            // The launcher's stderr says why (a plant that runs but serves no parameters, or
            // never started its clock).
            let why = launcher
                .as_mut()
                .map(|g| g.kill_for_stderr())
                .unwrap_or_default();
            panic!("plant of {dep} never reached k = {k_min}; its launcher's stderr:\n{why}");
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// The pid process `who` of deployment `dep` wrote, once it exists.
pub fn pid_of(dep: &str, who: &str, limit: Duration) -> i32 {
    let until = Instant::now() + limit;
    let p = pid_path(dep, who);
    loop {
        if let Some(pid) = std::fs::read_to_string(&p)
            .ok()
            .and_then(|s| s.trim().parse().ok())
        {
            return pid;
        }
        assert!(Instant::now() < until, "{} never appeared", p.display());
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Waits until deployment `dep` has at least `n` nodes (an observer that has opened its ports
/// is one), failing at once with its stderr if `who` exited meanwhile; panics after `limit`.
/// The readiness signal for "the attach is up", instead of a sleep.
pub fn wait_for_nodes(dep: &str, n: usize, limit: Duration, who: &mut Guarded) {
    let nodes = paths(dep).0.join("nodes");
    // One directory per node (beside it, three monitor/lock files of that node).
    let count = || {
        std::fs::read_dir(&nodes)
            .map(|d| d.flatten().filter(|e| e.path().is_dir()).count())
            .unwrap_or(0)
    };
    let until = Instant::now() + limit;
    while count() < n {
        if let Some(why) = who.exited() {
            panic!("waiting for {n} node(s) in {dep}: {why}");
        }
        assert!(Instant::now() < until, "{dep} never had {n} node(s)");
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// The deployment's root directory and shared-memory prefix, as `monitor paths` prints them.
pub fn paths(dep: &str) -> (PathBuf, String) {
    let o = Command::new(bin("monitor"))
        .args(["paths", "--deployment", dep])
        .output_within(20);
    let out = String::from_utf8_lossy(&o.stdout);
    let get = |key: &str| {
        out.lines()
            .find_map(|l| l.strip_prefix(key))
            .unwrap_or_else(|| panic!("monitor paths printed {out}"))
            .to_string()
    };
    (PathBuf::from(get("root ")), get("prefix "))
}

/// Where the deployment keeps its pid files.
pub fn pid_path(dep: &str, who: &str) -> PathBuf {
    paths(dep).0.join(format!("{who}.pid"))
}

/// Files of the deployment still on disk: under its root (the token excepted, it stays by
/// design) and in /dev/shm with its prefix.
pub fn leftovers(dep: &str) -> Vec<PathBuf> {
    let (root, prefix) = paths(dep);
    leftovers_in(&root, &prefix)
}

/// Files under `root` (the token and the lock file excepted: they stay with the deployment) and
/// in /dev/shm starting with `prefix`: what a domain left behind.
pub fn leftovers_in(root: &Path, prefix: &str) -> Vec<PathBuf> {
    fn walk(d: &Path, out: &mut Vec<PathBuf>) {
        if let Ok(rd) = std::fs::read_dir(d) {
            for e in rd.flatten() {
                if e.file_type().map(|t| t.is_dir()).unwrap_or(false) {
                    walk(&e.path(), out);
                } else if e.file_name() != "token" && e.file_name() != "lock" {
                    out.push(e.path());
                }
            }
        }
    }
    let mut out = Vec::new();
    walk(root, &mut out);
    out.extend(
        std::fs::read_dir("/dev/shm")
            .unwrap()
            .flatten()
            .map(|e| e.path())
            .filter(|p| {
                p.file_name()
                    .map(|n| n.to_string_lossy().starts_with(prefix))
                    .unwrap_or(false)
            }),
    );
    out
}

/// summary.json of a report folder.
pub fn summary(dir: &Path) -> serde_json::Value {
    let p = dir.join("summary.json");
    serde_json::from_str(
        &std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display())),
    )
    .unwrap()
}

/// Runs `once(attempt)` for attempt 1, 2, … until it returns `Ok` (the check was made and
/// held; a failed check panics inside it) or `tries` of them returned `Err(why)`: runs a host
/// spell left unable to judge. Then it fails, naming every try's reason; it never passes one
/// it could not judge.
pub fn until_conclusive(tries: u32, mut once: impl FnMut(u32) -> Result<(), String>) {
    let mut why = Vec::new();
    for attempt in 1..=tries {
        match once(attempt) {
            Ok(()) => return,
            Err(e) => {
                eprintln!("try {attempt} inconclusive: {e}");
                why.push(e);
            }
        }
    }
    panic!("{tries} tries in a row inconclusive: {why:#?}");
}

/// The event periods of a summary.json under `events.<key>` (`safe_torque`,
/// `controller_silent`) as `(start_k, end_k, cycles)`.
pub fn periods(s: &serde_json::Value, key: &str) -> Vec<(u64, u64, u64)> {
    s["events"][key]
        .as_array()
        .unwrap_or_else(|| panic!("no events.{key} in the summary"))
        .iter()
        .map(|p| {
            (
                p["start_k"].as_u64().unwrap(),
                p["end_k"].as_u64().unwrap(),
                p["cycles"].as_u64().unwrap(),
            )
        })
        .collect()
}

/// signals.csv of a report folder as rows of cells (header dropped).
pub fn signal_rows(dir: &Path) -> Vec<Vec<String>> {
    std::fs::read_to_string(dir.join("signals.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(String::from).collect())
        .collect()
}

/// Writes a scenario file.
pub fn scenario(dir: &Path, name: &str, body: &str) -> PathBuf {
    let p = dir.join(format!("{name}.toml"));
    std::fs::write(&p, body).unwrap();
    p
}

/// A scenario of the paper's arm with defaults: `duration_s`, deployment `dep`, and `extra`
/// TOML appended (sections of its own).
pub fn plain_scenario(dir: &Path, name: &str, dep: &str, duration_s: f64, extra: &str) -> PathBuf {
    scenario(
        dir,
        name,
        &format!(
            "duration_s = {duration_s:?}\ndeployment = \"{dep}\"\n[plant]\n[controller]\n{extra}"
        ),
    )
}

/// `monitor run --no-plots SCEN --out OUT`, stderr piped, stdout discarded.
pub fn spawn_monitor_run(scen: &Path, out: &Path, limit: Duration) -> Guarded {
    Guarded::spawn(
        "monitor run",
        Command::new(bin("monitor"))
            .args(["run", "--no-plots"])
            .arg(scen)
            .arg("--out")
            .arg(out)
            .stdout(Stdio::null())
            .stderr(Stdio::piped()),
        limit,
    )
}

/// `monitor attach --no-plots --deployment DEP --out OUT`, stderr piped, stdout discarded.
pub fn spawn_attach(dep: &str, out: &Path, limit: Duration) -> Guarded {
    Guarded::spawn(
        "monitor attach",
        Command::new(bin("monitor"))
            .args(["attach", "--no-plots", "--deployment", dep, "--out"])
            .arg(out)
            .stdout(Stdio::null())
            .stderr(Stdio::piped()),
        limit,
    )
}

/// `plant run --config SCEN ARGS…`, stderr piped.
pub fn spawn_plant(scen: &Path, args: &[&str], limit: Duration) -> Guarded {
    Guarded::spawn(
        "plant",
        Command::new(bin("plant"))
            .arg("run")
            .args(args)
            .arg("--config")
            .arg(scen)
            .stderr(Stdio::piped()),
        limit,
    )
}

/// `controller run --config SCEN`, stderr piped.
pub fn spawn_controller(scen: &Path, limit: Duration) -> Guarded {
    Guarded::spawn(
        "controller",
        Command::new(bin("controller"))
            .args(["run", "--config"])
            .arg(scen)
            .stderr(Stdio::piped()),
        limit,
    )
}

/// A global allocator that counts allocations while [`COUNTING`] is set, for the tests that
/// prove a cycle allocates nothing. A test binary installs it with
/// `#[global_allocator] static A: e2e::Counting = e2e::Counting;`.
pub struct Counting;
/// Allocations (and reallocations) counted so far.
pub static ALLOCS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
/// Whether [`Counting`] counts.
pub static COUNTING: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

// SAFETY: every call is forwarded unchanged to the system allocator; counting touches atomics only.
unsafe impl std::alloc::GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: std::alloc::Layout) -> *mut u8 {
        if COUNTING.load(std::sync::atomic::Ordering::Relaxed) {
            ALLOCS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        }
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { std::alloc::System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: std::alloc::Layout) {
        // SAFETY: p came from System.alloc with layout l.
        unsafe { std::alloc::System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: std::alloc::Layout, n: usize) -> *mut u8 {
        if COUNTING.load(std::sync::atomic::Ordering::Relaxed) {
            ALLOCS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        }
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { std::alloc::System.realloc(p, l, n) }
    }
}

/// The repository's root (the parent of this crate).
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

/// The Python client's venv interpreter (`RAMP_PYTHON` overrides it); fails, naming the script
/// that makes it, when it is missing: its tests never pass unchecked.
pub fn venv_python() -> PathBuf {
    let p = std::env::var_os("RAMP_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo_root().join("clients/python/.venv/bin/python"));
    assert!(
        p.exists(),
        "{} is missing: run clients/python/setup.sh (it makes the venv with the iceoryx2 \
         package and Pinocchio)",
        p.display()
    );
    p
}

/// signals.csv's column names.
pub fn signal_header(dir: &Path) -> Vec<String> {
    std::fs::read_to_string(dir.join("signals.csv"))
        .unwrap()
        .lines()
        .next()
        .unwrap_or("")
        .split(',')
        .map(String::from)
        .collect()
}

/// The index of signals.csv's column `name` (tests read columns by name, so a column added
/// elsewhere moves nothing they check).
pub fn signal_col(dir: &Path, name: &str) -> usize {
    let h = signal_header(dir);
    h.iter()
        .position(|c| c == name)
        .unwrap_or_else(|| panic!("no column {name:?} in {}: {h:?}", dir.display()))
}

/// Whether process `pid` runs: it exists and is not a zombie (a child whose parent was killed
/// is a zombie until whoever adopted it reaps it).
pub fn running(pid: i32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Err(_) => false,
        // "pid (comm) S …": the state follows the last ')'.
        Ok(s) => s
            .rsplit_once(')')
            .and_then(|(_, rest)| rest.split_whitespace().next())
            .is_some_and(|st| st != "Z" && st != "X"),
    }
}

static RT_EXCLUSIVE: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Held by a test that busy-polls both cores (`monitor bench`), by one whose lockstep runs
/// take both cores (`monitor results`), and by the tests that count deadline misses of a
/// real-time run in the same test binary, so cargo's two test threads never run one beside
/// the other. (Test binaries themselves run one after another.)
pub fn rt_exclusive() -> std::sync::MutexGuard<'static, ()> {
    RT_EXCLUSIVE.lock().unwrap_or_else(|p| p.into_inner())
}

/// A report.txt without what only a live run measures: the setup lines of the processes and
/// the monitor (scheduling, deployment, recording, join, the timer floor, the domain), the
/// timing table's rows, the worst sensor-to-actuator line, the timer floor's overruns and the
/// driver's own timeline section (as the launcher sent it, or as the lockstep applied it). What is left is what the cycles themselves say: the run's
/// length, misses, sequence counts, changes, commissioning, events and tracking.
pub fn report_without_timing(text: &str) -> String {
    const LIVE_ONLY: [&str; 8] = [
        "scenario file",
        "plant scheduling",
        "controller scheduling",
        "monitor timer floor",
        "deployment",
        "recording",
        "join",
        "iceoryx2 domain",
    ];
    let mut out = Vec::new();
    let mut section = "";
    for line in text.lines() {
        if !line.starts_with(' ') && !line.is_empty() {
            section = if line.starts_with("timing") {
                "timing"
            } else if line.starts_with("timeline as ") {
                // the driver's own account of its timeline: sent by the launcher, or applied
                // by the lockstep
                "timeline"
            } else {
                "other"
            };
        }
        let body = line.trim_start();
        let keep = match section {
            "timeline" => false,
            "timing" => {
                !line.starts_with("  ")
                    || body.starts_with("metric")
                    || body.starts_with("measured where")
            }
            _ => {
                !LIVE_ONLY
                    .iter()
                    .any(|k| line.starts_with(&format!("  {k} ")))
                    && !line.starts_with("worst sensor-to-actuator")
            }
        };
        if keep {
            let l = match line.find("; the timer floor overran") {
                Some(i) => &line[..i],
                None => line,
            };
            out.push(l.trim_end().to_string());
        }
    }
    while out.last().is_some_and(|l| l.is_empty()) {
        out.pop();
    }
    out.join("\n")
}

/// `monitor sim --no-plots SCENARIO --out OUT`, and with `as_run` the lockstep following the
/// live run in that folder (its misses, the samples its controller saw and answered, the k of
/// its changes); panics with its output if it fails.
pub fn monitor_sim(scenario: &Path, out: &Path, as_run: Option<&Path>) {
    let mut c = Command::new(bin("monitor"));
    c.args(["sim", "--no-plots"])
        .arg(scenario)
        .arg("--out")
        .arg(out);
    if let Some(live) = as_run {
        c.arg("--as-run").arg(live);
    }
    let o = c.output_within(300);
    assert!(
        o.status.success(),
        "monitor sim: {}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

/// [`monitor_sim`] following the live run in `live`.
pub fn sim_as_run(scenario: &Path, live: &Path, out: &Path) {
    monitor_sim(scenario, out, Some(live));
}

/// `monitor run --no-plots SCENARIO --out OUT` to its end (2 minutes at most); panics with its
/// stderr if it fails.
pub fn monitor_run(scenario: &Path, out: &Path) {
    let o = spawn_monitor_run(scenario, out, Duration::from_secs(120)).wait();
    assert!(
        o.status.success(),
        "monitor run: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// Every row of `live`'s signals.csv is `sim`'s, to the printed digit; returns the rows and
/// the cycles the plant missed.
pub fn same_rows(live: &Path, sim: &Path, what: &str) -> (usize, usize) {
    let (a, b) = (signal_rows(live), signal_rows(sim));
    assert_eq!(a.len(), b.len(), "{what}: rows");
    for (ra, rb) in a.iter().zip(&b) {
        assert_eq!(ra, rb, "{what}: live and lockstep differ at t = {}", ra[0]);
    }
    let fc = signal_col(live, "flags");
    let missed = a
        .iter()
        .filter(|r| r[fc].parse::<u32>().unwrap() & protocol::flags::MISSED != 0)
        .count();
    (a.len(), missed)
}

/// The runs of consecutive missed cycles in a report folder's signals.csv, as (first k,
/// length), from each row's `flags` ([`protocol::flags::MISSED`]); also the rows' first and
/// last k, and whether every k between them has its row (a monitor that lost none).
pub fn miss_runs(dir: &Path) -> MissRuns {
    let (kc, fc) = (signal_col(dir, "k"), signal_col(dir, "flags"));
    let rows: Vec<(u64, u32)> = signal_rows(dir)
        .iter()
        .map(|r| (r[kc].parse().unwrap(), r[fc].parse().unwrap()))
        .collect();
    miss_runs_of(&rows)
}

/// What [`miss_runs`] finds.
#[derive(Debug, PartialEq)]
pub struct MissRuns {
    pub first_k: u64,
    pub last_k: u64,
    pub contiguous: bool,
    pub runs: Vec<(u64, u64)>,
}

/// [`miss_runs`] of rows (k, flags) in order.
pub fn miss_runs_of(rows: &[(u64, u32)]) -> MissRuns {
    let mut runs: Vec<(u64, u64)> = Vec::new();
    let mut contiguous = true;
    for (i, &(k, f)) in rows.iter().enumerate() {
        if i > 0 && k != rows[i - 1].0 + 1 {
            contiguous = false;
        }
        if f & protocol::flags::MISSED == 0 {
            continue;
        }
        match runs.last_mut() {
            Some((start, len)) if *start + *len == k => *len += 1,
            _ => runs.push((k, 1)),
        }
    }
    MissRuns {
        first_k: rows.first().map_or(0, |r| r.0),
        last_k: rows.last().map_or(0, |r| r.0),
        contiguous,
        runs,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn miss_runs_are_found_with_their_first_k_and_a_gap_is_seen() {
        let m = protocol::flags::MISSED;
        let rows = [(10, 0), (11, m), (12, m | 2), (13, 0), (14, m), (15, 4)];
        let r = miss_runs_of(&rows);
        assert_eq!(
            r,
            MissRuns {
                first_k: 10,
                last_k: 15,
                contiguous: true,
                runs: vec![(11, 2), (14, 1)]
            }
        );
        // A row lost breaks both the contiguity and a run across it.
        let r = miss_runs_of(&[(1, m), (3, m), (4, 0)]);
        assert!(!r.contiguous);
        assert_eq!(r.runs, vec![(1, 1), (3, 1)]);
    }
}
