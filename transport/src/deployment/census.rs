//! Who is in a deployment: pid files, the node census, a peer's state.

use super::*;
#[allow(unused_imports)]
use iceoryx2::config::Config;
use iceoryx2::identifiers::UniqueNodeId;
#[allow(unused_imports)]
use iceoryx2::node::NodeView;
#[allow(unused_imports)]
use iceoryx2::prelude::*;
#[allow(unused_imports)]
use std::os::unix::fs::{DirBuilderExt, MetadataExt, OpenOptionsExt, PermissionsExt};
#[allow(unused_imports)]
use std::path::PathBuf;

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

/// How long a node must look dead before it is cleaned: a precaution, so that no state a node
/// passes through for a moment (while it is created or torn down) gets its resources removed.
pub const DEAD_CONFIRM: std::time::Duration = std::time::Duration::from_millis(50);

/// Counts the live and dead nodes of deployment `name`; when `clean` is set, the nodes that
/// are still dead [`DEAD_CONFIRM`] after they were first seen dead are cleaned.
pub fn scan_nodes(name: &str, clean: bool) -> Result<NodeCensus, DeploymentError> {
    let cfg = config(name)?;
    let first = list(name, &cfg, None)?;
    if !clean || first.dead_ids.is_empty() {
        return Ok(first);
    }
    std::thread::sleep(DEAD_CONFIRM);
    list(name, &cfg, Some(&first.dead_ids))
}

/// One listing; dead nodes whose id is in `clean` are cleaned.
fn list(
    name: &str,
    cfg: &Config,
    clean: Option<&[UniqueNodeId]>,
) -> Result<NodeCensus, DeploymentError> {
    let mut census = NodeCensus::default();
    Node::<ipc::Service>::list(cfg, |state| {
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
                let id = *view.id();
                census.dead_ids.push(id);
                if clean.is_some_and(|c| c.contains(&id))
                    && view.try_remove_stale_resources().is_ok()
                {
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
pub const LOOP_NODES: [&str; 4] = ["plant", "plant-params", "controller", "controller-settings"];

/// What [`scan_nodes`] found.
#[derive(Debug, Default)]
pub struct NodeCensus {
    /// Names of live nodes.
    pub alive: Vec<String>,
    pub dead: usize,
    /// Ids of the dead nodes.
    pub dead_ids: Vec<UniqueNodeId>,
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

/// What iceoryx2 knows of a peer process, by node name (the loop's shared liveness rules:
/// [`protocol::liveness`]).
pub use protocol::liveness::NodeState as PeerState;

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
