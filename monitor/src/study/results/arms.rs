//! The arms section of RESULTS.md: the shipped arm scenarios under each scheme.

use super::*;

/// The URDF arms shipped under `models/`, as their scenarios configure them; the
/// `published-*` ones are `monitor scenario`'s for the descriptions in `models/published/`
/// (armature 0.1, no controller settings but the scheme).
pub const ARM_SCENARIOS: [&str; 13] = [
    "arm3-noisefree",
    "arm3-hp30",
    "ur5-noisefree",
    "ur5-hp30",
    "panda-noisefree",
    "panda-hp30",
    "panda-payload-noisefree",
    "published-franka_panda",
    "published-ur5",
    "published-ur10",
    "published-kinova_j2s6s200",
    "published-unitree_z1",
    "published-xarm7",
];

/// The white noise (RMS, rad) on q of the published arms' noisy rows.
pub const ARM_Q_NOISE_RAD: f64 = 0.001;

/// The other arms: each arm scenario in lockstep (seed 1) with its own controller (mf), the
/// model-free PID bound (M̄ = the scenario's initial M̄, N̄ = 0) and computed torque with the
/// true model. Every figure is computed here.
pub fn arms_section(dir: &Path) -> Result<String, StudyError> {
    use crate::scenario;
    let mut md = String::from(
        "\n## Other arms: URDF models, n joints (lockstep, seed 1)\n\n\
The same binaries and the same model-free controller on the arms of `models/` (gravity 9.81 m/s² along −z). \
The hand-written arms' scenarios set `initial_m`, the order of each joint's inertia (a gain scale, see `controller/src/config.rs`), \
and the eigenvalue floor below the lightest joint; `pid` uses that M̄ with N̄ = 0 (with the paper's M̄ = I the wrist joints \
of these arms, 0.0001–0.03 kg·m², are unstable at 1 kHz). The `published-*` scenarios are what `monitor scenario --armature 0.1` \
writes for the descriptions in `models/published/`: no controller setting but the scheme (M̄ starts at I), a reference about \
each joint's mid-range posture. Every scheme runs there with its defaults (pid, adrc and tdc with M̄ = I, the same scale mf starts from), \
noise-free and with 1 mrad RMS of white noise on q (q̇ clean, as a velocity sensor's). The plant saturates each torque at the \
file's `<limit effort>`: `saturated` counts the cycles it clipped. max |e| and RMS are the worst joint's, after the \
scenario's `judge_after_s`.\n\n\
| scenario | joints | q noise | controller | max \\|e\\| (rad) | worst joint | RMS e (rad) | M̄ rel. err | saturated | diverged |\n|---|---|---|---|---|---|---|---|---|---|\n",
    );
    // (arm, q noise, controller, RMS e) of the published arms, for the findings below
    let mut scores: Vec<(&str, String, String, f64)> = Vec::new();
    for name in ARM_SCENARIOS {
        let path = dir.join(format!("{name}.toml"));
        let base = scenario::Scenario::load(&path)?;
        let published = name.starts_with("published-");
        // Each case: a label and the settings written over the shipped ones.
        let mut cases: Vec<(String, &str)> = Vec::new();
        let shipped = base.controller.mf().map(|m| (m.regressor, m.window_s));
        if published {
            // No controller setting but the scheme: the defaults, and the paper's form.
            cases.push((
                "mf (paper: position, T = 0.1 s)".into(),
                "regressor = \"position\"\nwindow_s = 0.1",
            ));
            cases.push(("mf (defaults: velocity, T = 0.05 s)".into(), ""));
            cases.push(("mf (defaults, m_reg = 0.01)".into(), "m_reg = 0.01"));
        } else if let Some((controller::estimator::Regressor::Velocity, w)) = shipped {
            // A scenario shipped with the velocity regressor is also run with the paper's scheme.
            cases.push((
                "mf (paper, T = 0.2 s)".into(),
                "regressor = \"position\"\nwindow_s = 0.2",
            ));
            cases.push((format!("mf-v (as shipped, T = {w} s)"), ""));
        } else {
            cases.push(("mf".into(), ""));
        }
        cases.push(("pid".into(), "scheme = \"pid\""));
        if published {
            // The model-free baselines engineers use, with their defaults, on arms nobody
            // tuned anything for.
            cases.push(("adrc".into(), "scheme = \"adrc\""));
            cases.push(("tdc".into(), "scheme = \"tdc\""));
        }
        cases.push(("computed-torque".into(), "scheme = \"computed-torque\""));
        // The published arms also with white noise on q (q̇ stays clean, as a velocity sensor's).
        let noises: &[Option<f64>] = if published {
            &[None, Some(ARM_Q_NOISE_RAD)]
        } else {
            &[None]
        };
        for &noise in noises {
            for (label, settings) in &cases {
                let mut file = base.clone();
                let overlay: toml::Table = toml::from_str(settings)
                    .map_err(|e| ConfigError::new(&path, format!("{label}: {e}")))?;
                file.controller = file
                    .controller
                    .overlaid(&overlay)
                    .map_err(|e| ConfigError::new(&path, format!("{label}: {e}")))?;
                let noise_cell = match noise {
                    Some(rms) => {
                        file.plant.noise.q = plant::config::NoiseConfig {
                            kind: plant::config::NoiseKindConfig::White,
                            rms: Some(vec![rms; file.trajectory.joints.len()]),
                            ..Default::default()
                        };
                        format!("{} mrad", rms * 1e3)
                    }
                    None if base.plant.noise.q.kind != plant::config::NoiseKindConfig::None => {
                        "as shipped".to_string()
                    }
                    None => "none".to_string(),
                };
                let scheme = file.controller.kind();
                let p = scenario::prepare_parsed(&path, file)?;
                let run = lockstep::run(&p);
                let ks: Vec<u64> = run.changes.iter().map(|c| c.0).collect();
                let t = tracking(&run.rows, p.file.judge_after_s, &ks, 0.004);
                let (j, max) =
                    t.overall
                        .max
                        .iter()
                        .copied()
                        .enumerate()
                        .fold(
                            (0, 0.0f64),
                            |a, (j, v)| if v > a.1 || v.is_nan() { (j, v) } else { a },
                        );
                let rms = t.overall.rms.iter().copied().fold(0.0f64, f64::max);
                let m_err = if scheme == Scheme::ComputedTorque {
                    "-".to_string()
                } else {
                    format!("{:.3}", t.m_rel_err_rms)
                };
                let saturated = run
                    .rows
                    .iter()
                    .filter(|r| r.flags & protocol::flags::SATURATED != 0)
                    .count();
                if published && scheme != Scheme::ComputedTorque {
                    let r = if t.diverged { f64::INFINITY } else { rms };
                    scores.push((name, noise_cell.clone(), label.clone(), r));
                }
                md.push_str(&format!(
                    "| {name} | {} | {noise_cell} | {label} | {max:.5} | {} | {rms:.6} | {m_err} | {saturated} | {} |\n",
                    p.joints,
                    j + 1,
                    if t.diverged { "**yes**" } else { "no" }
                ));
            }
        }
    }
    md.push_str(&defaults_findings(&scores));
    Ok(md)
}

/// Where mf with its defaults is not the best model-free controller on RMS e, arm by arm: the
/// findings of the published arms, computed from their rows.
fn defaults_findings(scores: &[(&str, String, String, f64)]) -> String {
    let defaults = |l: &str| l.starts_with("mf (defaults");
    let mut lose = Vec::new();
    let mut win = 0;
    let mut cases = 0;
    let mut seen: Vec<(&str, &str)> = Vec::new();
    for (arm, noise, _, _) in scores {
        if seen.contains(&(*arm, noise.as_str())) {
            continue;
        }
        seen.push((arm, noise));
        let of_case: Vec<_> = scores
            .iter()
            .filter(|s| s.0 == *arm && s.1 == *noise)
            .collect();
        let Some(mine) = of_case.iter().find(|s| defaults(&s.2)) else {
            continue;
        };
        cases += 1;
        let better: Vec<String> = of_case
            .iter()
            .filter(|s| !s.2.starts_with("mf") && s.3 < mine.3)
            .map(|s| format!("{} {:.6}", s.2, s.3))
            .collect();
        if better.is_empty() {
            win += 1;
        } else {
            lose.push(format!(
                "{arm} (q noise {noise}): mf {:.6} against {}",
                mine.3,
                better.join(", ")
            ));
        }
    }
    let mut o = format!(
        "\nmf with its defaults has the lowest RMS e of the model-free controllers (pid, adrc, tdc, all with their defaults) \
in {win} of {cases} published-arm cases."
    );
    if lose.is_empty() {
        o.push('\n');
    } else {
        o.push_str(" Where it loses:\n\n");
        for l in lose {
            o.push_str(&format!("- {l}\n"));
        }
    }
    o
}

/// `p` relative to `base`, for links in RESULTS.md.
pub(crate) fn pathdiff(p: &Path, base: &Path) -> String {
    scenario::relative_path(p, base)
        .to_string_lossy()
        .into_owned()
}
