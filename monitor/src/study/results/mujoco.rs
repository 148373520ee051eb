//! The MuJoCo section of RESULTS.md: the Menagerie arms of `models/menagerie/`, stepped by
//! MuJoCo, under every scheme with its defaults.

use super::arms::{overlaid, run_arm_case, white_q_noise, ArmOutcome, ARM_Q_NOISE_RAD};
use super::*;

/// The Menagerie arms shipped under `models/menagerie/`, by their generated scenarios.
pub const MENAGERIE_ARMS: [&str; 5] = [
    "panda_nohand",
    "wx250s",
    "so101",
    "omy_3m",
    "flexiv_rizon4s",
];

/// The schemes of the table: a label and the settings over the scenario's.
const CASES: [(&str, &str); 5] = [
    ("mf", ""),
    ("pid", "scheme = \"pid\""),
    ("adrc", "scheme = \"adrc\""),
    ("tdc", "scheme = \"tdc\""),
    ("computed-torque", "scheme = \"computed-torque\""),
];

/// Every Menagerie arm in MuJoCo, lockstep, seed 1, each scheme with its defaults, noise-free
/// and with 1 mrad of white q noise; then where computed torque tracks within 0.005 rad,
/// whether mf does.
pub fn mujoco_section(dir: &Path) -> Result<String, StudyError> {
    if !cfg!(feature = "mujoco") {
        return Ok(format!(
            "\n## Arms from MuJoCo Menagerie, stepped by MuJoCo\n\nNot in this build: {}.\n",
            dynamics::NO_MUJOCO
        ));
    }
    struct Job {
        arm: &'static str,
        path: std::path::PathBuf,
        file: Scenario,
        label: &'static str,
        noise: Option<f64>,
    }
    let mut jobs = Vec::new();
    for arm in MENAGERIE_ARMS {
        let path = dir.join(format!("menagerie-{arm}.toml"));
        let base = crate::scenario::Scenario::load(&path)?;
        for noise in [None, Some(ARM_Q_NOISE_RAD)] {
            for (label, settings) in CASES {
                let mut file = overlaid(&base, &path, label, settings)?;
                if let Some(rms) = noise {
                    file.plant.noise.q = white_q_noise(rms, file.trajectory.joints.len());
                }
                jobs.push(Job {
                    arm,
                    path: path.clone(),
                    file,
                    label,
                    noise,
                });
            }
        }
    }
    let out: Vec<ArmOutcome> = par_map(&jobs, |j| run_arm_case(&j.path, j.file.clone()))
        .into_iter()
        .collect::<Result<_, _>>()?;
    let mut md = format!(
        "\n## Arms from MuJoCo Menagerie, stepped by MuJoCo (lockstep, seed 1)\n\n\
The plant is MuJoCo {} here, not this project's dynamics: the arms of `models/menagerie/` (five Menagerie models with \
their meshes stripped) with their makers' armature, damping, `frictionloss`, joint limits, integrator and actuator force \
ranges, the actuators removed and the command applied as joint torque (`dynamics/src/mujoco.rs`). The scenarios are \
what `monitor scenario` writes for them: no controller setting but the scheme. Computed torque takes the chain read \
from MuJoCo's compiled model (its M and N equal MuJoCo's to 1e-15; dry friction as Coulomb friction). max |e| and RMS \
are the worst joint's after 1 s; `saturated` counts the cycles the plant clipped a torque to its force range.\n\n\
| arm | joints | q noise | controller | max \\|e\\| (rad) | worst joint | RMS e (rad) | saturated | diverged |\n\
|---|---|---|---|---|---|---|---|---|\n",
        mujoco_version()
    );
    let (mut feasible, mut tracked, mut misses) = (0, 0, Vec::new());
    for (i, (j, o)) in jobs.iter().zip(&out).enumerate() {
        let noise = j
            .noise
            .map_or("none".to_string(), |r| format!("{} mrad", r * 1e3));
        md.push_str(&format!(
            "| {} | {} | {noise} | {} | {:.5} | {} | {:.6} | {} | {} |\n",
            j.arm,
            o.joints,
            j.label,
            o.max,
            o.worst_joint + 1,
            o.rms,
            o.saturated,
            if o.diverged { "**yes**" } else { "no" }
        ));
        if j.label == "computed-torque" && !o.diverged && o.max < 0.005 {
            feasible += 1;
            // mf is the first case of the same arm and noise
            let mf = &out[i + 1 - CASES.len()];
            if !mf.diverged && mf.max < 0.005 {
                tracked += 1;
            } else {
                misses.push(format!("{} ({noise}: {:.4} rad)", j.arm, mf.max));
            }
        }
    }
    let diverged: Vec<String> = jobs
        .iter()
        .zip(&out)
        .filter(|(_, o)| o.diverged)
        .map(|(j, _)| format!("{} {}", j.arm, j.label))
        .collect();
    md.push_str(&format!(
        "\nWhere computed torque with the true model is under 0.005 rad ({feasible} of {} cases), mf with its defaults is \
too in {tracked}{}. Diverged: {}.\n",
        jobs.len() / CASES.len(),
        if misses.is_empty() { String::new() } else { format!("; not in {}", misses.join(", ")) },
        if diverged.is_empty() { "none".to_string() } else { diverged.join(", ") }
    ));
    Ok(md)
}

fn mujoco_version() -> &'static str {
    #[cfg(feature = "mujoco")]
    return dynamics::mujoco::VERSION;
    #[cfg(not(feature = "mujoco"))]
    "-"
}
