//! Where a deployment's iceoryx2 resources live, and why no other user can touch them.
//!
//! Threat model (docs/design.md §10): other local users of the machine, not root and not the network.
//! They must not read a deployment's streams, drive its plant, block it (squatting, pre-creating
//! or corrupting its files), or make its processes touch files outside it (symlinks).
//!
//! - **A per-user home** ([`home`]): `$RAMP_RUNTIME_DIR` if set, else `$XDG_RUNTIME_DIR/ramp`,
//!   else `/tmp/ramp-<uid>`. Created mode 0700; an existing one is checked with `lstat` (never
//!   followed): a real directory, owned by us, no group or other bits. Anything else is refused
//!   with its path, owner and mode, never repaired. In a sticky `/tmp` nobody else can rename or
//!   replace a directory we own, so what we checked stays ours.
//! - **A deployment** is a directory `<home>/<name>/` (0700, checked the same way), the iceoryx2
//!   root path. Only its user can create, list or replace anything in it.
//! - **Unguessable shared-memory names**: segments live in the world-listable `/dev/shm`, so
//!   their prefix is `ramp_<uid>_<token>_` with a 64-bit random token kept in the deployment
//!   directory (`token`, 0600, created exclusively, never followed). Nobody can pre-create or
//!   squat names they cannot predict. After a node is created every `/dev/shm` file with the
//!   prefix is verified: ours, or an error; iceoryx2's 0666 management file is tightened to 0600
//!   (it is ours: tightening our own file is not repairing foreign state).
//! - **Clean-up** removes only entries of our own deployment directory and our own prefix that
//!   we own, by name, without following links (directory walks use the entry's own type); the
//!   token stays so that every process of the deployment keeps agreeing on the prefix.

use iceoryx2::config::Config;
use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use std::os::unix::fs::{DirBuilderExt, MetadataExt, OpenOptionsExt, PermissionsExt};
use std::path::PathBuf;

/// The deployment used when none is named.
pub const DEFAULT_DEPLOYMENT: &str = "ramp";

/// The deployment-name rule, the same in every process: the command line's `--deployment`,
/// else the scenario's `deployment`, else [`DEFAULT_DEPLOYMENT`].
pub fn resolve_name(cli: Option<String>, scenario: Option<String>) -> String {
    cli.or(scenario)
        .unwrap_or_else(|| DEFAULT_DEPLOYMENT.to_string())
}

/// Overrides the per-user home of deployments.
pub const RUNTIME_DIR_ENV: &str = "RAMP_RUNTIME_DIR";
/// Name of the token file in a deployment directory.
pub const TOKEN_FILE: &str = "token";
/// Subscriber buffer of every stream (a second of samples), and most subscribers per stream.
pub const SUBSCRIBER_BUFFER: usize = 1024;
pub const MAX_SUBSCRIBERS: usize = 8;
/// The deployment's iceoryx2 config file, in its root directory.
pub const CONFIG_FILE: &str = "iceoryx2.toml";

/// The iceoryx2 domain given by `--iox2-config FILE` (process-wide; see [`use_config_file`]).
#[derive(Debug, Clone)]
struct Domain {
    file: PathBuf,
    cfg: Config,
    /// The config's root path, with a trailing '/'.
    root: String,
    prefix: String,
}

static DOMAIN: std::sync::OnceLock<Domain> = std::sync::OnceLock::new();

/// Makes every deployment of this process use the iceoryx2 domain of `file` (`--iox2-config`)
/// instead of its private one under [`home`]: its root path and prefix, as written by another
/// tool (a zenoh tunnel's mirror on a host that only sees the tunnel, or a hand-written domain).
/// The deployment name still names the services. The same rules hold as for a deployment:
/// the file must be a regular file of ours, not writable by anyone else (never followed
/// through a link); its root path must be a private directory of ours (created 0700 if
/// missing), dedicated to the domain (clean-up removes our files under it, never the config file
/// itself). One domain file per deployment (pid files live in the root). Call once, before any
/// deployment is opened; a second call fails.
pub fn use_config_file(file: &std::path::Path) -> Result<(), DeploymentError> {
    let err =
        |e: String| DeploymentError::Refused(format!("--iox2-config {}: {e}", file.display()));
    let f = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NOFOLLOW)
        .open(file)
        .map_err(|e| err(e.to_string()))?;
    let m = f.metadata().map_err(|e| err(e.to_string()))?;
    if !m.is_file() || m.uid() != uid() || m.mode() & 0o022 != 0 {
        return Err(err(format!(
            "not a file of ours that only we can write (owner {}, mode {:o}); refusing to use it",
            owner_name(m.uid()),
            m.mode() & 0o7777
        )));
    }
    let mut text = String::new();
    use std::io::Read;
    (&f).take(1 << 20)
        .read_to_string(&mut text)
        .map_err(|e| err(e.to_string()))?;
    let cfg: Config = toml::from_str(&text).map_err(|e| err(e.to_string()))?;
    let mut root = cfg.global.root_path().to_string();
    if !root.ends_with('/') {
        root.push('/');
    }
    if !root.starts_with('/') {
        return Err(err(format!("global.root-path {root:?} is not absolute")));
    }
    let prefix = cfg.global.prefix.to_string();
    if prefix.is_empty() {
        return Err(err("global.prefix is empty".into()));
    }
    // SAFETY: umask only sets the process's file mode mask.
    unsafe { libc::umask(0o077) };
    let dir = PathBuf::from(root.trim_end_matches('/'));
    private_dir(&dir).map_err(|e| err(e.to_string()))?;
    let abs = std::fs::canonicalize(file).unwrap_or_else(|_| file.to_path_buf());
    DOMAIN
        .set(Domain {
            file: abs,
            cfg,
            root,
            prefix,
        })
        .map_err(|_| err("a domain is already set in this process".into()))
}

/// The `--iox2-config` file in use, if any.
pub fn domain_file() -> Option<PathBuf> {
    DOMAIN.get().map(|d| d.file.clone())
}

fn uid() -> u32 {
    // SAFETY: getuid has no failure mode and touches no memory.
    unsafe { libc::getuid() }
}

/// Where this user's deployments live (not created; see [`home`]).
pub fn home_path() -> PathBuf {
    if let Some(d) = std::env::var_os(RUNTIME_DIR_ENV).filter(|d| !d.is_empty()) {
        return PathBuf::from(d);
    }
    if let Some(d) = std::env::var_os("XDG_RUNTIME_DIR").filter(|d| !d.is_empty()) {
        return PathBuf::from(d).join("ramp");
    }
    PathBuf::from(format!("/tmp/ramp-{}", uid()))
}

fn owner_name(uid: u32) -> String {
    // SAFETY: getpwuid returns a pointer to static storage or null; read at once.
    let pw = unsafe { libc::getpwuid(uid) };
    if pw.is_null() {
        return format!("uid {uid}");
    }
    // SAFETY: pw_name of a non-null passwd entry is a valid C string.
    let name = unsafe { std::ffi::CStr::from_ptr((*pw).pw_name) };
    format!("{} (uid {uid})", name.to_string_lossy())
}

/// Checks that `dir` is a real directory (not a link), owned by us, with no group or other
/// permission bits.
pub fn check_private_dir(dir: &std::path::Path) -> Result<(), DeploymentError> {
    let m = std::fs::symlink_metadata(dir).map_err(|source| DeploymentError::Io {
        what: dir.display().to_string(),
        source,
    })?;
    let what = if m.file_type().is_symlink() {
        Some("is a symbolic link")
    } else if !m.is_dir() {
        Some("is not a directory")
    } else if m.uid() != uid() {
        Some("belongs to another user")
    } else if m.mode() & 0o077 != 0 {
        Some("is open to group or other users")
    } else {
        None
    };
    match what {
        None => Ok(()),
        Some(w) => Err(DeploymentError::Refused(format!(
            "{} {w} (owner {}, mode {:o}); refusing to use it. Remove it if it is yours, or set \
             {RUNTIME_DIR_ENV} to a private directory",
            dir.display(),
            owner_name(m.uid()),
            m.mode() & 0o7777
        ))),
    }
}

/// Creates `dir` (0700) unless it exists, then checks it ([`check_private_dir`]).
fn private_dir(dir: &std::path::Path) -> Result<(), DeploymentError> {
    match std::fs::DirBuilder::new().mode(0o700).create(dir) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
        Err(e) => {
            return Err(DeploymentError::Io {
                what: format!("cannot create {}", dir.display()),
                source: e,
            })
        }
    }
    check_private_dir(dir)
}

/// The per-user home, created and checked.
pub fn home() -> Result<PathBuf, DeploymentError> {
    let h = home_path();
    if let Some(parent) = h.parent() {
        if std::env::var_os(RUNTIME_DIR_ENV).is_none()
            && std::env::var_os("XDG_RUNTIME_DIR").is_some()
        {
            // $XDG_RUNTIME_DIR itself must be ours and private too.
            check_private_dir(parent)?;
        }
    }
    private_dir(&h)?;
    Ok(h)
}

/// The services of one deployment, by role.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// plant → controller, monitor: [`crate::Sample`].
    Samples,
    /// controller → plant, monitor: [`crate::Command`].
    Commands,
    /// controller → monitor: [`crate::Telemetry`].
    Telemetry,
    /// plant → monitor: [`crate::Truth`].
    Truth,
    /// CLI / launcher → plant: [`crate::ParamRequest`] / [`crate::ParamResponse`].
    Params,
    /// CLI / launcher → controller: [`crate::SettingsRequest`] / [`crate::SettingsResponse`].
    Settings,
    /// Event: the plant published a sample.
    SampleReady,
    /// Event: the controller published a command.
    CommandReady,
}

impl Role {
    pub const fn suffix(self) -> &'static str {
        match self {
            Role::Samples => "samples",
            Role::Commands => "commands",
            Role::Telemetry => "telemetry",
            Role::Truth => "truth",
            Role::Params => "params",
            Role::Settings => "settings",
            Role::SampleReady => "sample_ready",
            Role::CommandReady => "command_ready",
        }
    }
}

/// Why a deployment (or a port, or a parameter request of it) could not be used. Each variant
/// carries the whole sentence a user reads; the variant says which kind of failure it is.
#[derive(Debug, thiserror::Error)]
pub enum DeploymentError {
    /// The deployment's name breaks the naming rule.
    #[error("deployment name {0:?} must be 1 to 32 characters of A-Z, a-z, 0-9, '_' or '-'")]
    Name(String),
    /// A file or directory that is not ours, not private, a link, or not what it should be:
    /// refused, nothing touched.
    #[error("{0}")]
    Refused(String),
    /// The file system said no (`what`: the path and the operation).
    #[error("{what}: {source}")]
    Io {
        what: String,
        #[source]
        source: std::io::Error,
    },
    /// iceoryx2 said no (`what`: the node, service or port; `detail`: iceoryx2's error).
    #[error("{what}: {detail}")]
    Iceoryx { what: String, detail: String },
    /// A parameter request that cannot be built (too many names, a name too long).
    #[error("{0}")]
    Request(String),
    /// No plant serves the deployment's parameters.
    #[error("no running plant in deployment {dep:?} ({detail}); start one with `plant run` or `monitor run`")]
    NoPlant { dep: String, detail: String },
    /// No controller serves the deployment's settings.
    #[error("no running controller in deployment {dep:?} ({detail}); start one with `controller run` or `monitor run`")]
    NoController { dep: String, detail: String },
    /// The plant (or controller: `who`) did not answer in time.
    #[error("the {who} of deployment {dep:?} did not answer within {secs:.1} s")]
    Timeout {
        who: &'static str,
        dep: String,
        secs: f64,
    },
}

impl DeploymentError {
    /// iceoryx2's error `e` while doing `what`.
    pub fn iox(what: impl Into<String>, e: impl std::fmt::Display) -> Self {
        DeploymentError::Iceoryx {
            what: what.into(),
            detail: e.to_string(),
        }
    }
}

/// Checks a deployment name: 1–32 of `[A-Za-z0-9_-]`.
pub fn validate_name(name: &str) -> Result<(), DeploymentError> {
    let ok = !name.is_empty()
        && name.len() <= 32
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-');
    if ok {
        Ok(())
    } else {
        Err(DeploymentError::Name(name.to_string()))
    }
}

/// The deployment's root directory (not created; see [`config`]).
pub fn root_path(name: &str) -> String {
    if let Some(d) = DOMAIN.get() {
        return d.root.clone();
    }
    format!("{}/{name}/", home_path().display())
}

/// The deployment's token: read from its directory, or created there (exclusively, 0600,
/// never through a link) by the first process of the deployment.
fn token(dir: &std::path::Path) -> Result<String, DeploymentError> {
    let p = dir.join(TOKEN_FILE);
    let err = |source: std::io::Error| DeploymentError::Io {
        what: p.display().to_string(),
        source,
    };
    let mut raw = [0u8; 8];
    // SAFETY: getrandom writes at most raw.len() bytes into raw.
    let got = unsafe { libc::getrandom(raw.as_mut_ptr().cast(), raw.len(), 0) };
    if got == raw.len() as isize {
        let fresh: String = raw.iter().map(|b| format!("{b:02x}")).collect();
        // Written whole under a private name, then linked into place: a process starting at the
        // same moment sees no token or a complete one, never an empty file. `link` does not
        // replace an existing token (the first process's wins).
        let tmp = dir.join(format!(".{TOKEN_FILE}.{}.{fresh}", std::process::id()));
        match write_whole(&tmp, &p, fresh.as_bytes(), |a, b| std::fs::hard_link(a, b)) {
            Ok(()) => return Ok(fresh),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
            Err(e) => return Err(err(e)),
        }
    }
    let f = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NOFOLLOW)
        .open(&p)
        .map_err(err)?;
    let m = f.metadata().map_err(err)?;
    if !m.is_file() || m.uid() != uid() || m.mode() & 0o077 != 0 {
        return Err(DeploymentError::Refused(format!(
            "{} is not a private file of ours (owner {}, mode {:o}); refusing to use it",
            p.display(),
            owner_name(m.uid()),
            m.mode() & 0o7777
        )));
    }
    let mut t = String::new();
    use std::io::Read;
    (&f).take(64).read_to_string(&mut t).map_err(err)?;
    let t = t.trim().to_string();
    if t.len() != 16 || !t.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Err(DeploymentError::Refused(format!(
            "{}: not a deployment token",
            p.display()
        )));
    }
    Ok(t)
}

/// The deployment's shared-memory prefix (its files in /dev/shm start with it): our uid and
/// the deployment's random token, so no other user can predict it. Creates the deployment's
/// directory and token if needed.
pub fn prefix(name: &str) -> Result<String, DeploymentError> {
    validate_name(name)?;
    if let Some(d) = DOMAIN.get() {
        return Ok(d.prefix.clone());
    }
    home()?;
    let dir = PathBuf::from(root_path(name).trim_end_matches('/'));
    private_dir(&dir)?;
    Ok(format!("ramp_{}_{}_", uid(), token(&dir)?))
}

/// The service name of `role` in deployment `name`.
pub fn service_name(name: &str, role: Role) -> Result<ServiceName, DeploymentError> {
    let s = format!("ramp/{name}/{}", role.suffix());
    ServiceName::new(&s).map_err(|e| DeploymentError::iox(format!("service name {s:?}"), e))
}

/// The iceoryx2 config of deployment `name`: its private root directory and unguessable
/// prefix, created and checked if needed.
pub fn config(name: &str) -> Result<Config, DeploymentError> {
    // Every file iceoryx2 creates for us (sockets, segments, locks) is then private to the user.
    // SAFETY: umask only sets the process's file mode mask.
    unsafe { libc::umask(0o077) };
    if let Some(d) = DOMAIN.get() {
        validate_name(name)?;
        return Ok(d.cfg.clone());
    }
    let pre = prefix(name)?;
    let root = root_path(name);
    let mut cfg = Config::default();
    let path = Path::new(root.as_bytes())
        .map_err(|e| DeploymentError::iox(format!("root path {root}"), e))?;
    cfg.global.set_root_path(&path);
    cfg.global.prefix = FileName::new(pre.as_bytes())
        .map_err(|e| DeploymentError::iox(format!("prefix {pre}"), e))?;
    // The QoS of [`pubsub`] as the domain's defaults: a tool that creates the services first
    // from this file (a zenoh tunnel started before the loop) creates them as the loop opens
    // them; with iceoryx2's default buffer of 2 the loop's open would fail.
    let ps = &mut cfg.defaults.publish_subscribe;
    ps.subscriber_max_buffer_size = SUBSCRIBER_BUFFER;
    ps.max_subscribers = MAX_SUBSCRIBERS;
    ps.enable_safe_overflow = true;
    write_config_file(name, &cfg)?;
    Ok(cfg)
}

/// The deployment's iceoryx2 config as a file (`<root>/iceoryx2.toml`), so that tools outside
/// this project load the same domain: the `iox2` CLI (`iox2 --config FILE service list`), the
/// Python client, a zenoh tunnel. Rewritten (whole, then renamed into place) by every process
/// that opens the deployment when its content differs; removed with the deployment's other
/// files when it is idle.
pub fn config_file_path(name: &str) -> PathBuf {
    if let Some(d) = DOMAIN.get() {
        return d.file.clone();
    }
    PathBuf::from(format!("{}{CONFIG_FILE}", root_path(name)))
}

fn write_config_file(name: &str, cfg: &Config) -> Result<(), DeploymentError> {
    let p = config_file_path(name);
    let err = |e: String| DeploymentError::Refused(format!("{}: {e}", p.display()));
    let text = format!(
        "# iceoryx2 domain of ramp deployment {name:?} (written by its processes; do not edit)\n{}",
        toml::to_string(cfg).map_err(|e| err(e.to_string()))?
    );
    if std::fs::read_to_string(&p).ok().as_deref() == Some(text.as_str()) {
        return Ok(());
    }
    let tmp = p.with_extension(format!("toml.{}.tmp", std::process::id()));
    write_whole(&tmp, &p, text.as_bytes(), |a, b| std::fs::rename(a, b))
        .map_err(|e| err(e.to_string()))
}

/// Writes `data` to the new private file `tmp` (0600, exclusive, never through a link), puts it
/// at `dest` with `place` (`hard_link`: only if `dest` does not exist; `rename`: replacing it),
/// and removes `tmp`: a reader sees no file or a whole one.
fn write_whole(
    tmp: &std::path::Path,
    dest: &std::path::Path,
    data: &[u8],
    place: fn(&std::path::Path, &std::path::Path) -> std::io::Result<()>,
) -> std::io::Result<()> {
    let written = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .custom_flags(libc::O_NOFOLLOW)
        .open(tmp)
        .and_then(|mut f| {
            use std::io::Write;
            f.write_all(data)
        });
    let placed = written.and_then(|_| place(tmp, dest));
    let _ = std::fs::remove_file(tmp);
    placed
}

/// Removes group and other bits from what iceoryx2 made in the deployment's directory (it makes
/// `nodes/` and `services/` 0750), walking without following links and touching only our own
/// entries, through descriptors opened with `O_NOFOLLOW`.
fn secure_root(name: &str, tightened: &mut Vec<PathBuf>) {
    fn walk(dir: &std::path::Path, tightened: &mut Vec<PathBuf>) {
        let Ok(rd) = std::fs::read_dir(dir) else {
            return;
        };
        for e in rd.flatten() {
            let (Ok(ft), Ok(m)) = (e.file_type(), e.metadata()) else {
                continue;
            };
            if ft.is_symlink() || m.uid() != uid() {
                continue;
            }
            let p = e.path();
            if m.mode() & 0o077 != 0 {
                let want = if ft.is_dir() { 0o700 } else { m.mode() & 0o700 };
                let opened = std::fs::OpenOptions::new()
                    .read(true)
                    .custom_flags(
                        libc::O_NOFOLLOW | if ft.is_dir() { libc::O_DIRECTORY } else { 0 },
                    )
                    .open(&p);
                // Sockets cannot be opened; their bits come from our umask (077) anyway.
                if let Ok(f) = opened {
                    if f.set_permissions(std::fs::Permissions::from_mode(want))
                        .is_ok()
                    {
                        tightened.push(p.clone());
                    }
                }
            }
            if ft.is_dir() {
                walk(&p, tightened);
            }
        }
    }
    let root = PathBuf::from(root_path(name).trim_end_matches('/'));
    if check_private_dir(&root).is_ok() {
        walk(&root, tightened);
    }
}

/// Makes the deployment's files private and checks that nothing foreign is among them: in its
/// directory, group and other bits are removed from our own entries; in /dev/shm every file
/// with its prefix must be ours (else an error naming it), and group or other bits on ours
/// (iceoryx2 makes its management file 0666) are removed. Called after a node and after the
/// ports are created. Returns what was tightened.
pub fn secure(name: &str) -> Result<Vec<PathBuf>, DeploymentError> {
    let pre = prefix(name)?;
    let mut tightened = Vec::new();
    secure_root(name, &mut tightened);
    let rd = match std::fs::read_dir("/dev/shm") {
        Ok(rd) => rd,
        Err(_) => return Ok(tightened),
    };
    for e in rd.flatten() {
        if !e.file_name().to_string_lossy().starts_with(&pre) {
            continue;
        }
        let p = e.path();
        let Ok(m) = std::fs::symlink_metadata(&p) else {
            continue;
        };
        if m.uid() != uid() || !m.is_file() {
            return Err(DeploymentError::Refused(format!(
                "{} is not ours (owner {}, mode {:o}); refusing to run beside it",
                p.display(),
                owner_name(m.uid()),
                m.mode() & 0o7777
            )));
        }
        if m.mode() & 0o077 != 0 {
            // Through a descriptor opened without following links: the file we checked.
            if let Ok(f) = std::fs::OpenOptions::new()
                .read(true)
                .custom_flags(libc::O_NOFOLLOW)
                .open(&p)
            {
                if f.set_permissions(std::fs::Permissions::from_mode(0o600))
                    .is_ok()
                {
                    tightened.push(p);
                }
            }
        }
    }
    Ok(tightened)
}

/// Creates a node of deployment `name` with a readable node name.
pub fn node(name: &str, node_name: &str) -> Result<Node<ipc::Service>, DeploymentError> {
    let cfg = config(name)?;
    // iceoryx2 logs "No config file was loaded" at Info unless told otherwise.
    set_log_level_from_env_or(LogLevel::Warn);
    let nn = NodeName::new(node_name).map_err(|e| DeploymentError::iox("node name", e))?;
    NodeBuilder::new()
        .config(&cfg)
        .name(&nn)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| {
            DeploymentError::iox(
                format!("cannot create iceoryx2 node in {}", root_path(name)),
                e,
            )
        })
        .and_then(|node| {
            secure(name)?;
            Ok(node)
        })
}

/// Where process `who` of deployment `name` writes its pid while it runs (inside the deployment's
/// private directory), so the monitor reports the scheduling of exactly this deployment's
/// processes.
pub fn pid_file(name: &str, who: &str) -> std::path::PathBuf {
    std::path::PathBuf::from(format!("{}{who}.pid", root_path(name)))
}

/// Writes this process's pid file (see [`pid_file`]); removed by [`remove_pid_file`].
pub fn write_pid_file(name: &str, who: &str) {
    let _ = std::fs::write(pid_file(name, who), std::process::id().to_string());
}

/// Removes this process's pid file, if it is still ours.
pub fn remove_pid_file(name: &str, who: &str) {
    let p = pid_file(name, who);
    if std::fs::read_to_string(&p).ok().as_deref() == Some(std::process::id().to_string().as_str())
    {
        let _ = std::fs::remove_file(p);
    }
}

/// Counts the live and dead nodes of deployment `name`; dead ones are cleaned when `clean` is set.
pub fn scan_nodes(name: &str, clean: bool) -> Result<NodeCensus, DeploymentError> {
    let cfg = config(name)?;
    let mut census = NodeCensus::default();
    Node::<ipc::Service>::list(&cfg, |state| {
        match state {
            NodeState::Alive(view) => {
                let who = view
                    .details()
                    .as_ref()
                    .map(|d| d.name().as_str().to_string())
                    .unwrap_or_else(|| "?".into());
                census.alive.push(who);
            }
            NodeState::Dead(view) => {
                census.dead += 1;
                if clean && view.try_remove_stale_resources().is_ok() {
                    census.cleaned += 1;
                }
            }
            _ => census.other += 1,
        }
        CallbackProgression::Continue
    })
    .map_err(|e| DeploymentError::iox(format!("cannot list nodes of deployment {name}"), e))?;
    Ok(census)
}

/// The node names of a running loop's own processes. Anything else (a monitor, a parameter
/// client, an observer in another language) only watches, and never makes a deployment "in use".
pub const LOOP_NODES: [&str; 3] = ["plant", "plant-params", "controller"];

/// What [`scan_nodes`] found.
#[derive(Debug, Default)]
pub struct NodeCensus {
    /// Names of live nodes.
    pub alive: Vec<String>,
    pub dead: usize,
    pub cleaned: usize,
    /// Inaccessible or undefined nodes.
    pub other: usize,
}

impl NodeCensus {
    /// The live nodes that belong to a running loop ([`LOOP_NODES`]).
    pub fn loop_members(&self) -> Vec<String> {
        self.alive
            .iter()
            .filter(|n| LOOP_NODES.contains(&n.as_str()))
            .cloned()
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_command_line_names_the_deployment_before_the_scenario_and_the_default_last() {
        let s = |x: &str| Some(x.to_string());
        assert_eq!(resolve_name(s("cli"), s("file")), "cli");
        assert_eq!(resolve_name(None, s("file")), "file");
        assert_eq!(resolve_name(None, None), DEFAULT_DEPLOYMENT);
    }

    #[test]
    fn processes_starting_together_agree_on_one_complete_token() {
        // 2000 rounds of 8 racing starts: writing the token in place (the first version) failed
        // this with "not a deployment token" (a reader saw the file before its content).
        let dir = std::env::temp_dir().join(format!("ramp-token-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::DirBuilder::new().mode(0o700).create(&dir).unwrap();
        for _round in 0..2000 {
            let _ = std::fs::remove_file(dir.join(TOKEN_FILE));
            let got: Vec<String> = std::thread::scope(|s| {
                let hs: Vec<_> = (0..8).map(|_| s.spawn(|| token(&dir).unwrap())).collect();
                hs.into_iter().map(|h| h.join().unwrap()).collect()
            });
            assert!(got.iter().all(|t| t == &got[0] && t.len() == 16), "{got:?}");
        }
        let left: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .flatten()
            .map(|e| e.file_name())
            .collect();
        assert_eq!(
            left,
            vec![std::ffi::OsString::from(TOKEN_FILE)],
            "no temporary file left"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn observers_are_not_loop_members() {
        let c = NodeCensus {
            alive: ["param-client", "monitor", "py-observer", "controller"]
                .map(String::from)
                .to_vec(),
            ..NodeCensus::default()
        };
        assert_eq!(c.loop_members(), vec!["controller".to_string()]);
    }
}

/// Files of deployment `name` left on disk that are ours: under its root path (walked without
/// following links; the token excluded) and in /dev/shm with its prefix.
pub fn leftover_files(name: &str) -> Vec<PathBuf> {
    let mut out = Vec::new();
    fn walk(dir: &std::path::Path, top: bool, out: &mut Vec<PathBuf>) {
        let Ok(rd) = std::fs::read_dir(dir) else {
            return;
        };
        for e in rd.flatten() {
            // The entry's own type: a link to a directory is a link, not a directory.
            let Ok(ft) = e.file_type() else { continue };
            if top && e.file_name().to_string_lossy().starts_with(TOKEN_FILE) {
                continue;
            }
            let owned = e.metadata().map(|m| m.uid() == uid()).unwrap_or(false);
            if ft.is_dir() && owned {
                walk(&e.path(), false, out);
            } else if owned {
                out.push(e.path());
            }
        }
    }
    let root = PathBuf::from(root_path(name).trim_end_matches('/'));
    if check_private_dir(&root).is_ok() {
        walk(&root, true, &mut out);
    }
    // A `--iox2-config` file inside its own root is the user's, not a leftover.
    if let Some(d) = DOMAIN.get() {
        out.retain(|p| std::fs::canonicalize(p).map_or(true, |c| c != d.file));
    }
    if let Ok(pre) = prefix(name) {
        if let Ok(rd) = std::fs::read_dir("/dev/shm") {
            for e in rd.flatten() {
                let ours = e.metadata().map(|m| m.uid() == uid()).unwrap_or(false);
                if ours && e.file_name().to_string_lossy().starts_with(&pre) {
                    out.push(e.path());
                }
            }
        }
    }
    out
}

/// Removes the deployment's leftover files once no node of it is alive: what
/// [`leftover_files`] lists (ours only, by name, links removed as links), then the empty
/// `nodes` and `services` directories. The deployment directory and its token stay. Returns what
/// was removed; does nothing while any node lives.
pub fn remove_if_idle(name: &str) -> Result<Vec<PathBuf>, DeploymentError> {
    let census = scan_nodes(name, true)?;
    if !census.alive.is_empty() {
        return Ok(Vec::new());
    }
    let mut removed = Vec::new();
    for f in leftover_files(name) {
        if std::fs::remove_file(&f).is_ok() {
            removed.push(f);
        }
    }
    let root = root_path(name);
    for sub in ["nodes", "services"] {
        let _ = std::fs::remove_dir(format!("{root}{sub}"));
    }
    Ok(removed)
}

/// A publish-subscribe service of a deployment.
pub type PubSub<T> =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>;
/// An event service of a deployment.
pub type Event = iceoryx2::service::port_factory::event::PortFactory<ipc::Service>;

/// Opens (or creates) the publish-subscribe service of `role` with the one QoS every process
/// uses: a second of subscriber buffer, and safe overflow, so a subscriber that lags (the
/// monitor) loses its oldest samples, not the newest. (What keeps a slow or dead subscriber from
/// blocking the loop is iceoryx2 0.10 itself: without safe overflow a full subscriber makes
/// `send` return `UnableToDeliver` for it, the others still get the sample; a run with safe
/// overflow off passed the monitor-SIGKILL test with a longest miss run of 2.)
pub fn pubsub<T: std::fmt::Debug + ZeroCopySend>(
    node: &Node<ipc::Service>,
    dep: &str,
    role: Role,
) -> Result<PubSub<T>, DeploymentError> {
    let name = service_name(dep, role)?;
    retry_in_creation(|| {
        node.service_builder(&name)
            .publish_subscribe::<T>()
            .subscriber_max_buffer_size(SUBSCRIBER_BUFFER)
            .enable_safe_overflow(true)
            .max_subscribers(MAX_SUBSCRIBERS)
            .open_or_create()
    })
    .map_err(|e| {
        DeploymentError::iox(
            format!("{} service of deployment {dep:?}", role.suffix()),
            e,
        )
    })
}

/// Runs `f` (an `open_or_create`) again while iceoryx2 says another process is still creating
/// the service (`HangsInCreation`: its static file is in the locked state past iceoryx2's open
/// timeout), up to 2 s, so a peer that is slow to start (a loaded machine) is waited for instead
/// of failing the run. Any other error is returned at once.
fn retry_in_creation<S, E: InCreation>(mut f: impl FnMut() -> Result<S, E>) -> Result<S, E> {
    let mut tries = 0;
    loop {
        match f() {
            Err(e) if e.in_creation() && tries < 40 => {
                tries += 1;
                std::thread::sleep(std::time::Duration::from_millis(50));
            }
            r => return r,
        }
    }
}

/// An `open_or_create` error that means "another process is still creating it", by iceoryx2's
/// own typed variants.
trait InCreation {
    fn in_creation(&self) -> bool;
}

impl InCreation
    for iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenOrCreateError
{
    fn in_creation(&self) -> bool {
        use iceoryx2::service::builder::publish_subscribe::{
            PublishSubscribeCreateError as C, PublishSubscribeOpenError as O,
            PublishSubscribeOpenOrCreateError as E,
        };
        matches!(
            self,
            E::PublishSubscribeOpenError(O::HangsInCreation)
                | E::PublishSubscribeCreateError(C::HangsInCreation)
        )
    }
}

impl InCreation for iceoryx2::service::builder::event::EventOpenOrCreateError {
    fn in_creation(&self) -> bool {
        use iceoryx2::service::builder::event::{
            EventCreateError as C, EventOpenError as O, EventOpenOrCreateError as E,
        };
        matches!(
            self,
            E::EventOpenError(O::HangsInCreation)
                | E::EventCreateError(C::IsBeingCreatedByAnotherInstance)
        )
    }
}

/// Opens (or creates) the event service of `role`.
pub fn event(node: &Node<ipc::Service>, dep: &str, role: Role) -> Result<Event, DeploymentError> {
    let name = service_name(dep, role)?;
    retry_in_creation(|| node.service_builder(&name).event().open_or_create()).map_err(|e| {
        DeploymentError::iox(format!("{} event of deployment {dep:?}", role.suffix()), e)
    })
}

/// What iceoryx2 knows of a peer process, by node name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PeerState {
    /// A node of that name holds its lock: the process lives (it may be stopped or slow).
    Alive,
    /// A node of that name exists but its lock is free: the process died without cleaning up
    /// (SIGKILL, crash).
    Dead,
    /// No node of that name: never started, or exited cleanly.
    Absent,
}

/// The state of the peer whose node is named `node_name` in deployment `dep`. Lists the
/// deployment's nodes (file-system work): call it when a stream has gone silent, not per cycle.
pub fn peer_state(dep: &str, node_name: &str) -> Result<PeerState, DeploymentError> {
    let cfg = config(dep)?;
    let mut state = PeerState::Absent;
    Node::<ipc::Service>::list(&cfg, |s| {
        let (is, alive) = match &s {
            NodeState::Alive(v) => (
                v.details()
                    .as_ref()
                    .map(|d| d.name().as_str() == node_name)
                    .unwrap_or(false),
                true,
            ),
            NodeState::Dead(v) => (
                v.details()
                    .as_ref()
                    .map(|d| d.name().as_str() == node_name)
                    .unwrap_or(false),
                false,
            ),
            _ => (false, false),
        };
        if is {
            state = if alive {
                PeerState::Alive
            } else {
                PeerState::Dead
            };
            if alive {
                return CallbackProgression::Stop;
            }
        }
        CallbackProgression::Continue
    })
    .map_err(|e| DeploymentError::iox(format!("cannot list nodes of deployment {dep}"), e))?;
    Ok(state)
}
