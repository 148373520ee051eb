//! The plant binary's commands that are not the real-time loop: `plant set` / `plant get`
//! (through the deployment's parameter client) and `plant simulate` (offline, no IPC).

use anyhow::{anyhow, bail, Context, Result};
use plant::{Planar2, TS};
use protocol::{read_str, ParamOp};
use std::path::PathBuf;
use std::time::Duration;
use transport::client::Outcome;
use transport::deployment;

/// Exit status of `plant set` / `plant get` when the plant answered neither the request nor
/// the question about its outcome (1 is "rejected").
pub const EXIT_UNKNOWN: i32 = 3;

/// `plant set` / `plant get`: exit 0 accepted, 1 rejected, 3 unknown (plant unreachable).
pub fn param_cli(dep: &str, op: ParamOp, args: &[String], timeout: f64) -> Result<i32> {
    let mut pairs: Vec<(&str, f64)> = Vec::new();
    for a in args {
        match op {
            ParamOp::Set => pairs.push(assignment(a)?),
            _ => pairs.push((a.as_str(), 0.0)),
        }
    }
    let req = transport::client::build(op, &pairs)?;
    if !(timeout.is_finite() && timeout > 0.0) {
        bail!("--timeout must be > 0");
    }
    let client = transport::client::ParamClient::connect(dep)?;
    let outcome = client.request_exact(&req, Duration::from_secs_f64(timeout));
    drop(client);
    // If the plant is gone too, this short-lived client leaves nothing behind.
    let _ = deployment::remove_if_idle(dep);
    let resp = match outcome? {
        Outcome::Answered(r) => r,
        Outcome::Asked(r) => {
            eprintln!(
                "plant: no answer within {timeout} s; the outcome below is the plant's, asked by the \
                 request's id"
            );
            r
        }
        Outcome::Unreachable => {
            eprintln!(
                "plant: unknown: plant unreachable (no answer to the request nor to the question \
                 about it within {timeout} s); check with `plant get`"
            );
            return Ok(EXIT_UNKNOWN);
        }
    };
    if resp.accepted == 0 {
        bail!("rejected: {}", read_str(&resp.reason));
    }
    match op {
        ParamOp::Set => println!(
            "accepted: holds from k = {} (epoch {})",
            resp.effective_k, resp.epoch
        ),
        _ => println!("# k = {}, epoch {}", resp.effective_k, resp.epoch),
    }
    for i in 0..resp.count as usize {
        println!("{}={}", read_str(&resp.names[i]), resp.values[i]);
    }
    Ok(0)
}

/// `plant simulate`'s arguments.
#[derive(clap::Args, Debug, Clone)]
pub struct SimArgs {
    /// Torque file: CSV with a header `t,tau1..taun` and one row per 1 ms period.
    #[arg(long)]
    pub torque: PathBuf,
    /// The paper's arm ("planar2", the default), a URDF file of a serial arm, or an MJCF file
    /// (stepped by MuJoCo unless `--engine builtin`).
    #[arg(long, default_value = "planar2")]
    pub model: String,
    /// Initial joint positions "q1,…,qn", rad (default zeros).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub q0: Option<Vec<f64>>,
    /// Initial joint velocities "qd1,…,qdn", rad/s (default zeros).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub qd0: Option<Vec<f64>>,
    /// Integrator steps per 1 ms period (1 to 1000; default: 4 RK4 steps, or more where the
    /// arm's damping over its inertia needs them for RK4 to stay stable, as the plant chooses;
    /// an MJCF file in MuJoCo: its own timestep split to divide 1 ms).
    #[arg(long)]
    pub substeps: Option<u32>,
    /// Gravity in the description's base frame "gx,gy,gz", m/s² (default: URDF 0,0,-9.81,
    /// MJCF the file's).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub gravity: Option<Vec<f64>>,
    /// NAME=VALUE parameter overrides (planar2: ZZ1R, FV1, …; URDF arms: payload.*).
    #[arg(long = "set")]
    pub set: Vec<String>,
    #[command(flatten)]
    pub chain: crate::ChainArgs,
}

/// `plant describe`'s arguments.
#[derive(clap::Args, Debug, Clone)]
pub struct DescribeArgs {
    /// A URDF file, or an MJCF file.
    #[arg(long)]
    pub model: PathBuf,
    #[command(flatten)]
    pub chain: crate::ChainArgs,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

/// `plant describe`: the chain a URDF or MJCF file reduces to, its locked joints, merged
/// bodies, warnings, and the engine that steps it.
pub fn describe(a: &DescribeArgs) -> Result<()> {
    let arm = crate::arm_of(&a.model, &a.chain, None)?;
    let dynamics::ArmSpec::Urdf {
        spec,
        engine,
        gravity,
        ..
    } = &arm
    else {
        bail!("{}: not a description file", a.model.display());
    };
    let d = plant::describe::Description::of(spec).on(engine, *gravity);
    if a.json {
        println!("{}", serde_json::to_string_pretty(&d)?);
    } else {
        print!("{}", d.text());
    }
    Ok(())
}

fn run_sim<M: dynamics::Manipulator<N>, const N: usize>(
    a: &SimArgs,
    text: &str,
    model: M,
    engine: &dynamics::Engine,
) -> Result<()> {
    let mut model = model;
    let names = a
        .set
        .iter()
        .map(|s| assignment(s).map_err(|e| anyhow!("--set {e}")))
        .collect::<Result<Vec<_>>>()?;
    let (m, unknown) = dynamics::with_model_params(&model, &names)?;
    if let Some(u) = unknown.first() {
        bail!(
            "--set {u}: unknown parameter (known: {})",
            model.param_names().join(", ")
        );
    }
    model = m;
    let rows = plant::offline::parse_torques(text, N)
        .map_err(|e| anyhow!("{}: {e}", a.torque.display()))?;
    let q0 = plant::offline::initial::<N>("--q0", a.q0.as_deref())?;
    let qd0 = plant::offline::initial::<N>("--qd0", a.qd0.as_deref())?;
    let stable = plant::integrator::stable_substeps(
        &model,
        &[dynamics::Vector::<N>::from(q0)],
        TS,
        plant::config::DEFAULT_SUBSTEPS,
    );
    let substeps = a.substeps.unwrap_or(stable);
    if !(1..=1000).contains(&substeps) {
        bail!("--substeps must be 1..=1000");
    }
    match engine {
        dynamics::Engine::BuiltIn => {
            if substeps < stable {
                eprintln!(
                    "plant: warning: --substeps {substeps} is below the {stable} this arm's damping \
                     over its inertia needs for RK4 to stay stable"
                );
            }
            print!(
                "{}",
                plant::offline::simulate(&model, q0, qd0, &rows, TS, substeps)
            );
        }
        #[cfg(feature = "mujoco")]
        dynamics::Engine::Mujoco(p) => {
            // An MJCF file steps at its own split unless --substeps says; a URDF at RK4's.
            let n = match (a.substeps, p.from_urdf()) {
                (Some(s), _) => s,
                (None, true) => substeps,
                (None, false) => 0,
            };
            let mut sim = dynamics::mujoco::MjSim::<N>::new(p, &q0, &qd0, n);
            if let Some(c) = dynamics::arm::chain_of(&model) {
                sim.set_payload(&c.payload);
                sim.set_joints(&c.links);
            }
            print!(
                "{}",
                plant::offline::simulate_by(q0, qd0, &rows, TS, |tau| sim.step(tau))
            );
            if let Some(l) = dynamics::mujoco::warnings_line("plant simulate") {
                eprintln!("{l}");
            }
        }
    }
    Ok(())
}

/// `NAME=VALUE` with VALUE a number (finite or not: whether it is physical is the plant's
/// call, which answers with the reason).
pub fn assignment(s: &str) -> Result<(&str, f64), AssignmentError> {
    let (n, v) = s
        .split_once('=')
        .ok_or_else(|| AssignmentError::Shape(s.to_string()))?;
    let v = v
        .trim()
        .parse::<f64>()
        .map_err(|_| AssignmentError::Number(s.to_string(), v.to_string()))?;
    Ok((n.trim(), v))
}

/// A `NAME=VALUE` argument that is not one.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AssignmentError {
    #[error("{0:?}: expected NAME=VALUE")]
    Shape(String),
    #[error("{0:?}: {1:?} is not a number")]
    Number(String, String),
}

/// `plant simulate`: integrate a torque file offline and print the states.
pub fn simulate(a: &SimArgs) -> Result<()> {
    let text = std::fs::read_to_string(&a.torque)
        .with_context(|| format!("reading {}", a.torque.display()))?;
    if a.model == "planar2" {
        if a.gravity.is_some() {
            bail!("--gravity applies to URDF arms (the paper's arm is horizontal)");
        }
        if !a.chain.options()?.is_default() {
            bail!("--tip, --lock and --armature apply to URDF arms");
        }
        return run_sim(a, &text, Planar2::default(), &dynamics::Engine::BuiltIn);
    }
    let g: Option<[f64; 3]> = match &a.gravity {
        None => None,
        Some(v) if v.len() == 3 => Some([v[0], v[1], v[2]]),
        Some(v) => bail!("--gravity takes three numbers gx,gy,gz, got {}", v.len()),
    };
    let arm = crate::arm_of(std::path::Path::new(&a.model), &a.chain, g)?;
    if let dynamics::ArmSpec::Urdf { spec, .. } = &arm {
        for w in &spec.warnings {
            eprintln!("plant: warning: {w}");
        }
    }
    let engine = arm.engine();
    let n = arm.joints();
    protocol::with_joints!(n, N => run_sim(a, &text, arm.build::<N>()?, &engine),
        else Err(dynamics::UrdfError::TooMany(n, protocol::MAX_JOINTS).into()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_assignment_is_a_name_an_equals_sign_and_a_number() {
        assert_eq!(assignment(" ZZ1R = 8.5 "), Ok(("ZZ1R", 8.5)));
        assert_eq!(assignment("FV1=-0.3"), Ok(("FV1", -0.3)));
        // NaN parses; the plant refuses it with its reason (non-physical), not the parser.
        assert!(assignment("ZZ1R=NaN").unwrap().1.is_nan());
        assert_eq!(
            assignment("ZZ1R"),
            Err(AssignmentError::Shape("ZZ1R".into()))
        );
        assert_eq!(
            assignment("ZZ1R=heavy"),
            Err(AssignmentError::Number("ZZ1R=heavy".into(), "heavy".into()))
        );
    }
}
