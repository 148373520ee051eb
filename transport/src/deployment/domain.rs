//! The iceoryx2 domain a process joins: the deployment's own, or one given by `--iox2-config`.

use super::*;
#[allow(unused_imports)]
use iceoryx2::config::Config;
#[allow(unused_imports)]
use iceoryx2::node::NodeView;
#[allow(unused_imports)]
use iceoryx2::prelude::*;
#[allow(unused_imports)]
use std::os::unix::fs::{DirBuilderExt, MetadataExt, OpenOptionsExt, PermissionsExt};
#[allow(unused_imports)]
use std::path::PathBuf;

/// The iceoryx2 domain given by `--iox2-config FILE` (process-wide; see [`use_config_file`]).
#[derive(Debug, Clone)]
pub(crate) struct Domain {
    pub(crate) file: PathBuf,
    pub(crate) cfg: Config,
    /// The config's root path, with a trailing '/'.
    pub(crate) root: String,
    pub(crate) prefix: String,
}

pub(crate) static DOMAIN: std::sync::OnceLock<Domain> = std::sync::OnceLock::new();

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
