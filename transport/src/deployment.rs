//! Where a deployment's iceoryx2 resources live, set in one place.
//!
//! A deployment is a name (default `ramp`). All its processes use the iceoryx2 root path
//! `/tmp/ramp-iox2/<name>/` (created mode 0700, never world-writable) and the shared-memory prefix
//! `ramp_<name>_`, so two deployments, or this project and another iceoryx2 user, cannot collide,
//! and a launcher can find and remove exactly the resources of one deployment.

use iceoryx2::config::Config;
use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use std::os::unix::fs::{DirBuilderExt, PermissionsExt};

/// The deployment used when none is named.
pub const DEFAULT_DEPLOYMENT: &str = "ramp";
/// Parent of every deployment's root path.
pub const ROOT_PARENT: &str = "/tmp/ramp-iox2";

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
            Role::SampleReady => "sample_ready",
            Role::CommandReady => "command_ready",
        }
    }
}

/// Error of setting up a deployment.
#[derive(Debug)]
pub struct DeploymentError(pub String);

impl std::fmt::Display for DeploymentError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}
impl std::error::Error for DeploymentError {}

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
        Err(DeploymentError(format!(
            "deployment name {name:?} must be 1 to 32 characters of A-Z, a-z, 0-9, '_' or '-'"
        )))
    }
}

/// The deployment's root directory.
pub fn root_path(name: &str) -> String {
    format!("{ROOT_PARENT}/{name}/")
}

/// The deployment's shared-memory prefix (files under /dev/shm start with it).
pub fn prefix(name: &str) -> String {
    format!("ramp_{}_", name.replace('-', "_"))
}

/// The service name of `role` in deployment `name`.
pub fn service_name(name: &str, role: Role) -> Result<ServiceName, DeploymentError> {
    let s = format!("ramp/{name}/{}", role.suffix());
    ServiceName::new(&s).map_err(|e| DeploymentError(format!("service name {s:?}: {e:?}")))
}

/// The iceoryx2 config of deployment `name`; creates its root directory (0700) if needed.
pub fn config(name: &str) -> Result<Config, DeploymentError> {
    validate_name(name)?;
    // Every file iceoryx2 creates for us (sockets, segments, locks) is then private to the user.
    // SAFETY: umask only sets the process's file mode mask.
    unsafe { libc::umask(0o077) };
    let root = root_path(name);
    for dir in [ROOT_PARENT, root.trim_end_matches('/')] {
        match std::fs::DirBuilder::new().mode(0o700).create(dir) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
            Err(e) => return Err(DeploymentError(format!("cannot create {dir}: {e}"))),
        }
        // An existing directory may have been made by someone else with looser bits.
        let meta = std::fs::metadata(dir).map_err(|e| DeploymentError(format!("{dir}: {e}")))?;
        if meta.permissions().mode() & 0o022 != 0 {
            std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o700)).map_err(|e| {
                DeploymentError(format!(
                    "{dir} is group/world writable and cannot be fixed: {e}"
                ))
            })?;
        }
    }
    let mut cfg = Config::default();
    let path = Path::new(root.as_bytes())
        .map_err(|e| DeploymentError(format!("root path {root}: {e:?}")))?;
    cfg.global.set_root_path(&path);
    let pre = prefix(name);
    cfg.global.prefix = FileName::new(pre.as_bytes())
        .map_err(|e| DeploymentError(format!("prefix {pre}: {e:?}")))?;
    Ok(cfg)
}

/// Creates a node of deployment `name` with a readable node name.
pub fn node(name: &str, node_name: &str) -> Result<Node<ipc::Service>, DeploymentError> {
    let cfg = config(name)?;
    // iceoryx2 logs "No config file was loaded" at Info unless told otherwise.
    set_log_level_from_env_or(LogLevel::Warn);
    let nn = NodeName::new(node_name).map_err(|e| DeploymentError(format!("node name: {e:?}")))?;
    NodeBuilder::new()
        .config(&cfg)
        .name(&nn)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| {
            DeploymentError(format!(
                "cannot create iceoryx2 node in {}: {e:?}",
                root_path(name)
            ))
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
    .map_err(|e| DeploymentError(format!("cannot list nodes of deployment {name}: {e:?}")))?;
    Ok(census)
}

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

/// Files of deployment `name` left on disk: under its root path and in /dev/shm with its prefix.
pub fn leftover_files(name: &str) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    fn walk(dir: &std::path::Path, out: &mut Vec<std::path::PathBuf>) {
        if let Ok(rd) = std::fs::read_dir(dir) {
            for e in rd.flatten() {
                let p = e.path();
                if p.is_dir() {
                    walk(&p, out);
                } else {
                    out.push(p);
                }
            }
        }
    }
    walk(
        std::path::Path::new(root_path(name).trim_end_matches('/')),
        &mut out,
    );
    let pre = prefix(name);
    if let Ok(rd) = std::fs::read_dir("/dev/shm") {
        for e in rd.flatten() {
            if e.file_name().to_string_lossy().starts_with(&pre) {
                out.push(e.path());
            }
        }
    }
    out
}

/// Removes the deployment's leftover files once no node of it is alive: the per-deployment
/// management segment iceoryx2 keeps in /dev/shm, and the (empty) root directories. Returns what
/// was removed; does nothing while any node lives.
pub fn remove_if_idle(name: &str) -> Result<Vec<std::path::PathBuf>, DeploymentError> {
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
    let _ = std::fs::remove_dir(root.trim_end_matches('/'));
    Ok(removed)
}

/// A publish-subscribe service of a deployment.
pub type PubSub<T> =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>;
/// An event service of a deployment.
pub type Event = iceoryx2::service::port_factory::event::PortFactory<ipc::Service>;

/// Opens (or creates) the publish-subscribe service of `role` with the one QoS every process
/// uses: a second of subscriber buffer, and safe overflow so that a slow or dead subscriber (the
/// monitor) can never block a publisher (the loop).
pub fn pubsub<T: std::fmt::Debug + ZeroCopySend>(
    node: &Node<ipc::Service>,
    dep: &str,
    role: Role,
) -> Result<PubSub<T>, DeploymentError> {
    node.service_builder(&service_name(dep, role)?)
        .publish_subscribe::<T>()
        .subscriber_max_buffer_size(1024)
        .enable_safe_overflow(true)
        .max_subscribers(8)
        .open_or_create()
        .map_err(|e| {
            DeploymentError(format!(
                "{} service of deployment {dep:?}: {e:?}",
                role.suffix()
            ))
        })
}

/// Opens (or creates) the event service of `role`.
pub fn event(node: &Node<ipc::Service>, dep: &str, role: Role) -> Result<Event, DeploymentError> {
    node.service_builder(&service_name(dep, role)?)
        .event()
        .open_or_create()
        .map_err(|e| {
            DeploymentError(format!(
                "{} event of deployment {dep:?}: {e:?}",
                role.suffix()
            ))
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
    .map_err(|e| DeploymentError(format!("cannot list nodes of deployment {dep}: {e:?}")))?;
    Ok(state)
}
