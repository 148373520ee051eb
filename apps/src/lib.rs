//! What the three binaries (`plant`, `controller`, `monitor`) are made of beyond parsing:
//! command-line flags that every real-time command takes (one definition flattened into each),
//! and each process's loop over its ports ([`plant_loop`], [`params`], [`controller_loop`]),
//! so the binaries stay parse → build → loop and the loops' cycles can be measured in tests.

pub mod controller_cmd;
pub mod controller_loop;
pub mod monitoring;
pub mod params;
pub mod plant_cmd;
pub mod plant_loop;
pub mod settings;

use rt::{RtOverrides, WaitMode};
use std::path::PathBuf;

/// Ends a binary's `main` the same way in all three: status 0 returns, another status exits
/// with it, an error is printed as `<name>: error: …` (with its causes) and exits 1.
pub fn exit_with(name: &str, r: anyhow::Result<i32>) {
    match r {
        Ok(0) => {}
        Ok(code) => std::process::exit(code),
        Err(e) => {
            eprintln!("{name}: error: {e:#}");
            std::process::exit(1);
        }
    }
}

/// `--iox2-config FILE`, taken by every command of every binary: the iceoryx2 domain (root
/// path, prefix, defaults) to use instead of the deployment's private one; `--deployment`
/// still names the services. See `transport::deployment::use_config_file`.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct DomainArgs {
    /// iceoryx2 config file of the domain to use (e.g. a zenoh tunnel's mirror on another
    /// host) instead of the deployment's private one; a file of ours, not writable by others.
    #[arg(long, global = true, value_name = "FILE")]
    pub iox2_config: Option<PathBuf>,
}

impl DomainArgs {
    /// Makes the process use the domain file, if one was given.
    pub fn apply(&self) -> Result<(), transport::DeploymentError> {
        match &self.iox2_config {
            Some(f) => transport::deployment::use_config_file(f),
            None => Ok(()),
        }
    }
}

/// Overrides of the scenario's `[rt.<process>]` section.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct RtArgs {
    /// SCHED_FIFO priority 1..=99, overriding the scenario (0: SCHED_OTHER).
    #[arg(long)]
    pub fifo_priority: Option<i32>,
    /// Pin to this CPU.
    #[arg(long)]
    pub cpu: Option<usize>,
    /// How to wait for the peer's message: event, poll or sleep-poll.
    #[arg(long)]
    pub wait: Option<WaitMode>,
}

impl RtArgs {
    pub fn overrides(&self) -> RtOverrides {
        RtOverrides {
            fifo_priority: self.fifo_priority,
            cpu: self.cpu,
            wait: self.wait,
        }
    }
}

/// How a URDF tree is reduced to the chain to simulate (`plant describe`, `plant simulate`,
/// `monitor scenario`): the same keys as `[plant]`'s `tip`, `lock` and `armature`.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct ChainArgs {
    /// The link the chain ends at (default: the last movable joint, or the link where the tree
    /// branches into two or more subtrees with movable joints, e.g. a hand with fingers).
    #[arg(long)]
    pub tip: Option<String>,
    /// Joints held at a position, "NAME=VALUE,…" (rad or m). Movable joints off the chain are
    /// locked at 0 clamped into their limits unless named here.
    #[arg(long, value_delimiter = ',')]
    pub lock: Vec<String>,
    /// Reflected rotor inertia added to M's diagonal, kg·m²: one value for every joint, or one
    /// per chain joint "A1,…,An".
    #[arg(long, value_delimiter = ',')]
    pub armature: Vec<f64>,
    /// What steps the arm: "builtin" or "mujoco" (default: MuJoCo for an MJCF file, built-in
    /// for a URDF). MuJoCo needs a build with `--features mujoco`.
    #[arg(long)]
    pub engine: Option<String>,
}

/// Whether a description file is MJCF (MuJoCo's XML) rather than URDF, by its extension.
pub fn is_mjcf(path: &std::path::Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("xml") || e.eq_ignore_ascii_case("mjcf"))
}

/// A URDF or MJCF file resolved as `[plant]` would resolve it (relative to the working
/// directory), with `gravity` given or the description's.
pub fn arm_of(
    path: &std::path::Path,
    chain: &ChainArgs,
    gravity: Option<[f64; 3]>,
) -> anyhow::Result<dynamics::ArmSpec> {
    let opts = chain.options()?;
    dynamics::ArmSpec::resolve(
        &path.to_string_lossy(),
        std::path::Path::new(""),
        gravity,
        &opts,
        chain.engine.as_deref(),
    )
    .map_err(|e| anyhow::anyhow!("{e}"))
}

/// The chain a URDF or MJCF file reduces to.
pub fn chain_of(
    path: &std::path::Path,
    opts: &dynamics::ChainOptions,
) -> anyhow::Result<dynamics::ChainSpec> {
    match dynamics::ArmSpec::resolve(
        &path.to_string_lossy(),
        std::path::Path::new(""),
        None,
        opts,
        None,
    )
    .map_err(|e| anyhow::anyhow!("{e}"))?
    {
        dynamics::ArmSpec::Urdf { spec, .. } => Ok(spec),
        dynamics::ArmSpec::Planar2(_) => {
            anyhow::bail!("{}: not a description file", path.display())
        }
    }
}

impl ChainArgs {
    pub fn options(&self) -> anyhow::Result<dynamics::ChainOptions> {
        let mut lock = std::collections::BTreeMap::new();
        for a in &self.lock {
            let (n, v) = plant_cmd::assignment(a).map_err(|e| anyhow::anyhow!("--lock {e}"))?;
            if lock.insert(n.to_string(), v).is_some() {
                anyhow::bail!("--lock {n}: given twice");
            }
        }
        Ok(dynamics::ChainOptions {
            tip: self.tip.clone(),
            lock,
            armature: match self.armature.as_slice() {
                [] => dynamics::Armature::None,
                [a] => dynamics::Armature::All(*a),
                many => dynamics::Armature::PerJoint(many.to_vec()),
            },
            mass_scale: None,
        })
    }
}
