//! `monitor scenario`: a ready scenario for a URDF or MJCF arm ([`scenario::generate`]), checked the way
//! `monitor run` will check it before it is written.

use anyhow::{bail, Context, Result};
use std::path::PathBuf;

/// `monitor scenario`'s arguments.
#[derive(clap::Args, Debug, Clone)]
pub struct ScenarioArgs {
    /// A URDF file, or an MJCF file (run in MuJoCo).
    #[arg(long)]
    pub model: PathBuf,
    #[command(flatten)]
    pub chain: crate::ChainArgs,
    /// How long the run lasts, s.
    #[arg(long, default_value_t = 8.0)]
    pub duration: f64,
    /// The largest excursion of each joint from the middle of its range, rad (m on a prismatic
    /// joint: 30 % of its range); never more than 30 % of a joint's range.
    #[arg(long, default_value_t = 0.3)]
    pub amplitude: f64,
    /// Write the scenario here (its `model` is then relative to it) instead of printing it.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

pub fn scenario_cmd(a: &ScenarioArgs) -> Result<()> {
    let opts = a.chain.options()?;
    let spec = crate::chain_of(&a.model, &opts)?;
    let mjcf = crate::is_mjcf(&a.model);
    let name = a
        .out
        .as_ref()
        .and_then(|o| o.file_stem())
        .or_else(|| a.model.file_stem())
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "arm".into());
    let model = match &a.out {
        Some(out) => {
            let dir = scenario::base_dir(out);
            std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
            scenario::relative_path(&a.model, &dir)
        }
        None => std::fs::canonicalize(&a.model)
            .with_context(|| format!("resolving {}", a.model.display()))?,
    };
    let req = scenario::generate::ScenarioRequest {
        model: model.to_string_lossy().into_owned(),
        tip: opts.tip.clone(),
        lock: opts.lock.iter().map(|(k, v)| (k.clone(), *v)).collect(),
        armature: a.chain.armature.clone(),
        duration_s: a.duration,
        amplitude: a.amplitude,
        name,
    };
    let text = scenario::generate::scenario_toml(&spec, &req)?;
    match &a.out {
        Some(out) => {
            if out.exists() {
                bail!("{} exists; not overwritten", out.display());
            }
            std::fs::write(out, &text).with_context(|| format!("writing {}", out.display()))?;
            // What `monitor run` will check, now: a file that fails it is removed.
            if let Err(e) = monitor::scenario::prepare(out) {
                let _ = std::fs::remove_file(out);
                bail!("the generated scenario does not load (a bug): {e}");
            }
            eprintln!(
                "monitor: wrote {} ({} joints of {:?}); run it with `monitor run {}`",
                out.display(),
                spec.joints(),
                spec.name,
                out.display()
            );
        }
        None => print!("{text}"),
    }
    for w in &spec.warnings {
        eprintln!("monitor: warning: {w}");
    }
    if a.chain.armature.is_empty() && !mjcf {
        // URDF has no rotor inertia; without it a wrist of 1e-4 kg·m² is what the controller
        // must hold at 1 kHz, and M̄ starts at I (RESULTS.md: the Kinova diverges so).
        eprintln!(
            "monitor: warning: no --armature: the scenario simulates the links' inertia only; real \
             arms add their motors' reflected inertia (MuJoCo Menagerie uses 0.1 kg·m² a joint)"
        );
    }
    Ok(())
}
