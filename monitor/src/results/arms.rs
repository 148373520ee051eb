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

/// The other arms: each arm scenario in lockstep (seed 1) with its own controller (mf), the
/// model-free PID bound (M̄ = the scenario's initial M̄, N̄ = 0) and computed torque with the
/// true model. Every figure is computed here.
pub fn arms_section(dir: &Path) -> Result<String, StudyError> {
    use crate::scenario;
    let mut md = String::from(
        "\n## Other arms: URDF models, n joints (lockstep, seed 1)\n\n\
The same binaries and the same model-free controller on the arms of `models/` (gravity 9.81 m/s² along −z). \
Each scenario sets `initial_m`, the order of each joint's inertia (a gain scale, see `controller/src/config.rs`), \
and the eigenvalue floor below the lightest joint. `pid` uses that M̄ with N̄ = 0 (with the paper's M̄ = I the wrist joints \
of these arms, 0.0001–0.03 kg·m², are unstable at 1 kHz). The `published-*` scenarios are what `monitor scenario --armature 0.1` \
writes for the descriptions in `models/published/`: no controller setting but the scheme (M̄ starts at I), a reference about \
each joint's mid-range posture; `adrc` and `tdc` run with their defaults there. The plant saturates each torque at the \
file's `<limit effort>`: `saturated` counts the cycles it clipped. max |e| and RMS are the worst joint's, after the \
scenario's `judge_after_s`.\n\n\
| scenario | joints | controller | max \\|e\\| (rad) | worst joint | RMS e (rad) | M̄ rel. err | saturated | diverged |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    for name in ARM_SCENARIOS {
        let path = dir.join(format!("{name}.toml"));
        let base = scenario::Scenario::load(&path)?;
        // A scenario shipped with the velocity regressor is also run with the paper's scheme.
        // Each case: a label and the settings written over the shipped ones.
        let mut cases: Vec<(String, &str)> = Vec::new();
        let shipped = base.controller.mf().map(|m| (m.regressor, m.window_s));
        if let Some((controller::estimator::Regressor::Velocity, w)) = shipped {
            cases.push((
                "mf (paper, T = 0.2 s)".into(),
                "regressor = \"position\"\nwindow_s = 0.2",
            ));
            cases.push((format!("mf-v (as shipped, T = {w} s)"), ""));
        } else {
            cases.push(("mf".into(), ""));
        }
        cases.push(("pid".into(), "scheme = \"pid\""));
        if name.starts_with("published-") {
            // The model-free baselines engineers use, with their defaults, on arms nobody
            // tuned anything for.
            cases.push(("adrc".into(), "scheme = \"adrc\""));
            cases.push(("tdc".into(), "scheme = \"tdc\""));
        }
        cases.push(("computed-torque".into(), "scheme = \"computed-torque\""));
        for (label, settings) in cases {
            let mut file = base.clone();
            let overlay: toml::Table = toml::from_str(settings)
                .map_err(|e| ConfigError::new(&path, format!("{label}: {e}")))?;
            file.controller = file
                .controller
                .overlaid(&overlay)
                .map_err(|e| ConfigError::new(&path, format!("{label}: {e}")))?;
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
            md.push_str(&format!(
                "| {name} | {} | {label} | {max:.5} | {} | {rms:.6} | {m_err} | {saturated} | {} |\n",
                p.joints,
                j + 1,
                if t.diverged { "**yes**" } else { "no" }
            ));
        }
    }
    Ok(md)
}

/// `p` relative to `base`, for links in RESULTS.md.
pub(crate) fn pathdiff(p: &Path, base: &Path) -> String {
    scenario::relative_path(p, base)
        .to_string_lossy()
        .into_owned()
}
