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
use iceoryx2::prelude::*;
use std::path::PathBuf;

mod census;
mod domain;
mod prune;
mod security;
mod services;
pub use census::*;
pub use domain::*;
pub use prune::*;
pub use security::*;
pub use services::*;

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
/// Name of the token file in a deployment directory (it stays, as the lock file
/// [`LOCK_FILE`] does).
pub const TOKEN_FILE: &str = "token";
/// Subscriber buffer of a cycle stream (a second of samples; each stream declares its own in
/// [`protocol::streams`]), and most subscribers per stream.
pub const SUBSCRIBER_BUFFER: usize = protocol::streams::CYCLE_BUFFER;
pub const MAX_SUBSCRIBERS: usize = 8;
/// The deployment's iceoryx2 config file, in its root directory.
pub const CONFIG_FILE: &str = "iceoryx2.toml";

/// The services of one deployment that are not streams: the two request services and the two
/// wake-up events. (A stream's service is named by its declaration in [`protocol::streams`].)
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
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
    named(name, role.suffix())
}

/// The service name of a stream in deployment `name`.
pub fn stream_service_name(
    name: &str,
    stream: &protocol::streams::Stream,
) -> Result<ServiceName, DeploymentError> {
    named(name, stream.name)
}

fn named(name: &str, last: &str) -> Result<ServiceName, DeploymentError> {
    let s = format!("ramp/{name}/{last}");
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
    // iceoryx2 removes the resources of every node it takes for dead whenever a node is
    // created or dropped and whenever a service is opened, from whichever process does so.
    // Here only the project decides what is dead and removes it: in [`node`] and
    // [`remove_if_idle`], and only nodes seen dead twice, [`DEAD_CONFIRM`] apart.
    cfg.global.node.cleanup_dead_nodes_on_creation = false;
    cfg.global.node.cleanup_dead_nodes_on_destruction = false;
    cfg.global.service.cleanup_dead_nodes_on_open = false;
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

pub(crate) fn write_config_file(name: &str, cfg: &Config) -> Result<(), DeploymentError> {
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

/// Creates a node of deployment `name` with a readable node name.
pub fn node(name: &str, node_name: &str) -> Result<Node<ipc::Service>, DeploymentError> {
    mark_in_use(name);
    let cfg = config(name)?;
    // iceoryx2 logs "No config file was loaded" at Info unless told otherwise.
    set_log_level_from_env_or(LogLevel::Warn);
    // The dead nodes of crashed peers (their ports hold service slots a restarted peer needs),
    // cleaned once confirmed dead (see [`config`]: iceoryx2's own clean-up is off).
    let _ = scan_nodes(name, true);
    // Shared against [`remove_if_idle`] until the node exists (it is alive to a census from
    // then on, and so are the ports it creates later).
    let _lock = lock(name, false);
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

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::DirBuilderExt;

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
