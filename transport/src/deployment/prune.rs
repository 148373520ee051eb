//! Pruning the runtime directory: every deployment leaves its directory and token under this
//! user's home, and a machine that runs many short deployments (tests, scripts) piles them up.
//! [`prune`] removes the ones no process uses any more and nothing has touched for a while;
//! `monitor run` prunes what has been idle for an hour when it starts, `monitor paths --prune`
//! on demand.

use super::*;
use std::os::unix::fs::{MetadataExt, OpenOptionsExt};
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

/// What [`prune`] did, by deployment name.
#[derive(Debug, Default, Clone, PartialEq, Eq)]
pub struct Pruned {
    /// Removed with their directory, token and shared memory.
    pub removed: Vec<String>,
    /// Kept: a node of theirs lives, or its state cannot be read (it cannot be ruled out).
    pub live: Vec<String>,
    /// Kept: something in the directory changed within the idle time.
    pub recent: Vec<String>,
    /// Emptied of our files but not removable (something not ours is left in it).
    pub left: Vec<String>,
}

/// The newest modification time in `dir`, the directory itself included (walked without
/// following links).
fn newest(dir: &Path) -> Option<SystemTime> {
    let mut t = std::fs::symlink_metadata(dir).ok()?.modified().ok()?;
    if let Ok(rd) = std::fs::read_dir(dir) {
        for e in rd.flatten() {
            let Ok(m) = e.path().symlink_metadata() else {
                continue;
            };
            let mt = if m.is_dir() {
                newest(&e.path())
            } else {
                m.modified().ok()
            };
            if let Some(mt) = mt {
                t = t.max(mt);
            }
        }
    }
    Some(t)
}

/// Marks deployment `name` as in use from now: its token's time, which [`prune`] reads again
/// under the deployment's lock before it removes anything (its own look at a deployment writes
/// the config and the lock file, never the token). Called by a launcher when it claims the
/// deployment and by every process creating a node. Without it, a deployment idle for an hour
/// that a process takes up again (a name used again, as a recycled pid makes a test's) could
/// lose its token to another launcher's prune between that process's first look at it and its
/// first node. Nothing when there is no token of ours yet.
pub fn mark_in_use(name: &str) {
    let root = PathBuf::from(root_path(name).trim_end_matches('/'));
    if check_private_dir(&root).is_err() {
        return;
    }
    if let Ok(t) = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NOFOLLOW)
        .open(root.join(TOKEN_FILE))
    {
        let _ = t.set_modified(SystemTime::now());
    }
}

/// Removes the empty directories of ours below `dir` (a dead node's directory left behind),
/// deepest first; links are not followed and nothing else is removed.
fn remove_empty_dirs(dir: &Path) {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return;
    };
    for e in rd.flatten() {
        let sub = e.path();
        let ours_dir = sub
            .symlink_metadata()
            .map(|m| m.is_dir() && m.uid() == uid())
            .unwrap_or(false);
        if ours_dir {
            remove_empty_dirs(&sub);
            // fails, and keeps it, unless it is empty now
            let _ = std::fs::remove_dir(&sub);
        }
    }
}

/// Removes every deployment under this user's home ([`home_path`]) whose nodes are all dead and
/// whose directory has not changed for `idle_for`: its leftover files and shared memory
/// ([`remove_if_idle`]), then its token, lock and any other file of ours at its top, then the
/// directory. A live deployment keeps everything, its token included; an entry that is not a
/// private directory of ours with a deployment's name is not touched. With a `--iox2-config`
/// domain in force nothing is pruned (its root is the user's).
pub fn prune(idle_for: Duration) -> Result<Pruned, DeploymentError> {
    let mut out = Pruned::default();
    if DOMAIN.get().is_some() {
        return Ok(out);
    }
    let home = home_path();
    let Ok(rd) = std::fs::read_dir(&home) else {
        return Ok(out);
    };
    check_private_dir(&home)?;
    let mut names: Vec<String> = rd
        .flatten()
        .filter_map(|e| e.file_name().into_string().ok())
        .filter(|n| validate_name(n).is_ok())
        .collect();
    names.sort();
    let now = SystemTime::now();
    for name in names {
        let dir = home.join(&name);
        if check_private_dir(&dir).is_err() {
            continue;
        }
        let age = newest(&dir)
            .and_then(|t| now.duration_since(t).ok())
            .unwrap_or_default();
        if age < idle_for {
            out.recent.push(name);
            continue;
        }
        let idle = match scan_nodes(&name, true) {
            Ok(c) => c.alive.is_empty() && c.other == 0,
            Err(_) => false,
        };
        if !idle {
            out.live.push(name);
            continue;
        }
        // `remove_if_idle` takes the deployment's lock and counts its nodes again: a process
        // that started since keeps everything.
        if remove_if_idle(&name).is_err()
            || scan_nodes(&name, false).map_or(true, |c| !c.alive.is_empty())
        {
            out.live.push(name);
            continue;
        }
        // Under the deployment's lock, and only if its token is still older than the idle time:
        // a deployment taken up since the first look ([`mark_in_use`]) keeps its token.
        let _lock = lock(&name, true);
        let still_idle = std::fs::symlink_metadata(dir.join(TOKEN_FILE))
            .and_then(|m| m.modified())
            .map_or(true, |t| now.duration_since(t).is_ok_and(|a| a >= idle_for));
        if !still_idle {
            out.recent.push(name);
            continue;
        }
        if let Ok(rd) = std::fs::read_dir(&dir) {
            for e in rd.flatten() {
                let ours_file = e
                    .path()
                    .symlink_metadata()
                    .map(|m| m.uid() == uid() && !m.is_dir())
                    .unwrap_or(false);
                if ours_file {
                    let _ = std::fs::remove_file(e.path());
                }
            }
        }
        remove_empty_dirs(&dir);
        match std::fs::remove_dir(&dir) {
            Ok(()) => out.removed.push(name),
            Err(_) => out.left.push(name),
        }
    }
    Ok(out)
}
