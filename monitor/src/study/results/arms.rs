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
which skips commissioning; `pid` uses that M̄ with N̄ = 0. The `published-*` scenarios are what `monitor scenario --armature 0.1` \
writes for the descriptions in `models/published/`: no controller setting but the scheme, a reference about each joint's \
mid-range posture. Every scheme runs there with its defaults: each finds every joint's inertia scale by commissioning \
before it closes the loop (`controller/src/commission.rs`), noise-free and with 1 mrad RMS of white noise on q (q̇ clean, \
as a velocity sensor's). The plant saturates each torque at the file's `<limit effort>`: `saturated` counts the cycles it \
clipped. max |e| and RMS are the worst joint's, after the scenario's `judge_after_s`.\n\n\
| scenario | joints | q noise | controller | max \\|e\\| (rad) | worst joint | RMS e (rad) | M̄ rel. err | saturated | diverged |\n|---|---|---|---|---|---|---|---|---|---|\n",
    );
    // Every case first, then the runs on both cores, then the rows in the order of the cases.
    let mut jobs: Vec<ArmJob> = Vec::new();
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
                "regressor = \"position\"\nwindow_s = 0.1\nn_source = { source = \"window\" }",
            ));
            cases.push((DEFAULTS_LABEL.into(), ""));
            // The defaults with the paper's N̄ instead of the time-delay one.
            cases.push((
                "mf (velocity, T = 0.05 s, N̄ of the window)".into(),
                "n_source = { source = \"window\" }",
            ));
        } else if let Some((controller::estimator::Regressor::Velocity, w)) = shipped {
            // A scenario shipped with the velocity regressor is also run with the paper's scheme.
            cases.push((
                "mf (paper, T = 0.2 s)".into(),
                "regressor = \"position\"\nwindow_s = 0.2\nn_source = { source = \"window\" }",
            ));
            cases.push((format!("mf-v (as shipped, T = {w} s)"), ""));
        } else {
            cases.push(("mf".into(), ""));
        }
        cases.push(("pid".into(), "scheme = \"pid\""));
        if published {
            // The model-free baselines engineers use, with their defaults, on arms nobody tuned
            // anything for: each finds the same scale by commissioning, as mf does.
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
                let mut file = overlaid(&base, &path, label, settings)?;
                let noise_cell = match noise {
                    Some(rms) => {
                        file.plant.noise.q = white_q_noise(rms, file.trajectory.joints.len());
                        format!("{} mrad", rms * 1e3)
                    }
                    None if base.plant.noise.q.kind != plant::config::NoiseKindConfig::None => {
                        "as shipped".to_string()
                    }
                    None => "none".to_string(),
                };
                jobs.push(ArmJob {
                    name,
                    path: path.clone(),
                    file,
                    label: label.clone(),
                    noise_cell,
                });
            }
        }
    }
    let out: Vec<ArmOutcome> = par_map(&jobs, |j| run_arm_case(&j.path, j.file.clone()))
        .into_iter()
        .collect::<Result<_, _>>()?;
    // (arm, q noise, controller, RMS e) of the published arms, for the findings below
    let mut scores: Vec<(&str, String, String, f64)> = Vec::new();
    for (j, o) in jobs.iter().zip(&out) {
        let published = j.name.starts_with("published-");
        if published && o.scheme != Scheme::ComputedTorque {
            let r = if o.diverged { f64::INFINITY } else { o.rms };
            scores.push((j.name, j.noise_cell.clone(), j.label.clone(), r));
        }
        let m_err = if o.scheme == Scheme::ComputedTorque {
            "-".to_string()
        } else {
            format!("{:.3}", o.m_err)
        };
        md.push_str(&format!(
            "| {} | {} | {} | {} | {:.5} | {} | {:.6} | {m_err} | {} | {} |\n",
            j.name,
            o.joints,
            j.noise_cell,
            j.label,
            o.max,
            o.worst_joint + 1,
            o.rms,
            o.saturated,
            if o.diverged { "**yes**" } else { "no" }
        ));
    }
    md.push_str(&defaults_findings(&scores));
    md.push_str(&armature_sweep(dir)?);
    Ok(md)
}

/// The label of mf with its defaults in the arms table.
const DEFAULTS_LABEL: &str = "mf (defaults: velocity, T = 0.05 s, N̄ by TDE after 1 s)";

/// White noise of `rms` rad on q of every joint (q̇ stays clean, as a velocity sensor's).
pub fn white_q_noise(rms: f64, joints: usize) -> plant::config::NoiseConfig {
    plant::config::NoiseConfig {
        kind: plant::config::NoiseKindConfig::White,
        rms: Some(vec![rms; joints]),
        ..Default::default()
    }
}

/// One run of the arms table.
struct ArmJob {
    name: &'static str,
    path: std::path::PathBuf,
    file: Scenario,
    label: String,
    noise_cell: String,
}

/// What one run of the arms table gives.
pub struct ArmOutcome {
    pub scheme: Scheme,
    pub joints: usize,
    /// The worst joint's max |e| after `judge_after_s`, rad.
    pub max: f64,
    pub worst_joint: usize,
    /// The worst joint's RMS e after `judge_after_s`, rad.
    pub rms: f64,
    pub m_err: f64,
    /// Cycles the plant clipped a torque to its rating.
    pub saturated: usize,
    pub diverged: bool,
    /// max |e| over the first second (k ≤ 1000), every joint, rad.
    pub first_max: f64,
    /// Saturated cycles in the first second.
    pub first_saturated: usize,
    /// Cycles of commissioning (the loop not closed yet).
    pub commissioning: usize,
}

/// `base` with `settings` (TOML) written over its `[controller]`; `label` names the case in an
/// error.
pub fn overlaid(
    base: &Scenario,
    path: &Path,
    label: &str,
    settings: &str,
) -> Result<Scenario, StudyError> {
    let overlay: toml::Table =
        toml::from_str(settings).map_err(|e| ConfigError::new(path, format!("{label}: {e}")))?;
    let mut file = base.clone();
    file.controller = file
        .controller
        .overlaid(&overlay)
        .map_err(|e| ConfigError::new(path, format!("{label}: {e}")))?;
    Ok(file)
}

/// One lockstep run of `file` (its paths relative to `path`), seed as the file says.
pub fn run_arm_case(path: &Path, file: Scenario) -> Result<ArmOutcome, StudyError> {
    let scheme = file.controller.kind();
    let p = crate::scenario::prepare_parsed(path, file)?;
    let run = lockstep::run(&p);
    let ks: Vec<u64> = run.changes.iter().map(|c| c.0).collect();
    let t = tracking(&run.rows, p.file.judge_after_s, &ks, 0.004);
    let (worst_joint, max) =
        t.overall
            .max
            .iter()
            .copied()
            .enumerate()
            .fold(
                (0, 0.0f64),
                |a, (j, v)| if v > a.1 || v.is_nan() { (j, v) } else { a },
            );
    Ok(ArmOutcome {
        scheme,
        joints: p.joints,
        max,
        worst_joint,
        rms: t.overall.rms.iter().copied().fold(0.0f64, f64::max),
        m_err: t.m_rel_err_rms,
        saturated: run
            .rows
            .iter()
            .filter(|r| r.flags & protocol::flags::SATURATED != 0)
            .count(),
        diverged: t.diverged,
        first_max: run
            .rows
            .iter()
            .filter(|r| r.k <= 1000)
            .map(|r| (0..r.joints).fold(0.0f64, |m, j| m.max((r.q[j] - r.q_ref[j]).abs())))
            .fold(0.0f64, |m, v| if v.is_nan() { f64::NAN } else { m.max(v) }),
        first_saturated: run
            .rows
            .iter()
            .filter(|r| r.k <= 1000 && r.flags & protocol::flags::SATURATED != 0)
            .count(),
        commissioning: run
            .rows
            .iter()
            .filter(|r| r.flags & protocol::flags::COMMISSIONING != 0)
            .count(),
    })
}

/// Where mf with its defaults is not the best model-free controller on RMS e, arm by arm: the
/// findings of the published arms, computed from their rows.
fn defaults_findings(scores: &[(&str, String, String, f64)]) -> String {
    findings_against(
        scores,
        "pid, adrc and tdc, each with its defaults (the scale found by commissioning)",
        |_| true,
    )
}

/// [`defaults_findings`] against the baselines whose labels `baseline` accepts.
fn findings_against(
    scores: &[(&str, String, String, f64)],
    what: &str,
    baseline: impl Fn(&str) -> bool,
) -> String {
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
            .filter(|s| !s.2.starts_with("mf") && baseline(&s.2) && s.3 < mine.3)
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
        "\nAgainst {what}: mf with its defaults has the lowest RMS e in {win} of {cases} published-arm cases."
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

/// The rotor inertias of the armature sweep, kg·m² per joint.
pub const SWEEP_ARMATURES: [f64; 5] = [0.0, 0.02, 0.1, 0.3, 1.0];

/// The controllers of the armature sweep: a label and the settings over the scenario's.
const SWEEP_CASES: [(&str, &str); 6] = [
    ("mf (defaults)", ""),
    (
        "mf, N̄ of the window (the paper's)",
        "n_source = { source = \"window\" }",
    ),
    ("pid", "scheme = \"pid\""),
    ("adrc", "scheme = \"adrc\""),
    ("tdc", "scheme = \"tdc\""),
    ("computed-torque", "scheme = \"computed-torque\""),
];

/// The published arms with other rotor inertias than the 0.1 kg·m² of their scenarios,
/// noise-free: why the defaults are the defaults. The alternatives that do better at 0.1 are
/// shown where they fail.
fn armature_sweep(dir: &Path) -> Result<String, StudyError> {
    let mut jobs = Vec::new();
    for name in ARM_SCENARIOS.iter().filter(|n| n.starts_with("published-")) {
        let path = dir.join(format!("{name}.toml"));
        let base = Scenario::load(&path)?;
        for a in SWEEP_ARMATURES {
            for (label, settings) in SWEEP_CASES {
                let mut file = overlaid(&base, &path, label, settings)?;
                file.plant.armature = Some(scenario::ArmatureConfig::All(a));
                jobs.push((name, a, path.clone(), file));
            }
        }
    }
    let out = par_map(&jobs, |(_, _, path, file)| run_arm_case(path, file.clone()))
        .into_iter()
        .collect::<Result<Vec<_>, _>>()?;
    let mut md = String::from(
        "\n### The same arms with other rotor inertias, and bare (noise-free, seed 1)\n\n\
`armature` adds a reflected rotor inertia to every joint (the scenarios above: 0.1 kg·m²); 0 is the description as its maker \
publishes it, with the wrist's bare link inertias. Each cell is the worst joint's max |e| after `judge_after_s`, rad; \
**bold**: over 0.005 rad, † diverged. Every controller runs with its defaults: the scale each finds by commissioning \
(`controller/src/commission.rs`), no setting per arm.\n\n| arm | armature (kg·m²) |",
    );
    for (label, _) in SWEEP_CASES {
        md.push_str(&format!(" {label} |"));
    }
    md.push_str("\n|---|---|");
    md.push_str(&"---|".repeat(SWEEP_CASES.len()));
    md.push('\n');
    let per_row = SWEEP_CASES.len();
    for (row, chunk) in out.chunks(per_row).enumerate() {
        let (name, a, _, _) = &jobs[row * per_row];
        md.push_str(&format!(
            "| {} | {a} |",
            name.trim_start_matches("published-")
        ));
        for o in chunk {
            let v = format!("{:.4}{}", o.max, if o.diverged { " †" } else { "" });
            if o.max > 0.005 || o.diverged {
                md.push_str(&format!(" **{v}** |"));
            } else {
                md.push_str(&format!(" {v} |"));
            }
        }
        md.push('\n');
    }
    md.push('\n');
    for (c, (label, _)) in SWEEP_CASES.iter().enumerate() {
        let of: Vec<&ArmOutcome> = out.iter().skip(c).step_by(per_row).collect();
        let under = of.iter().filter(|o| !o.diverged && o.max < 0.005).count();
        let worst = of.iter().map(|o| o.max).fold(0.0f64, f64::max);
        md.push_str(&format!(
            "- {label}: under 0.005 rad in {under} of {} cases; worst {worst:.4} rad\n",
            of.len(),
        ));
    }
    // where computed torque tracks, does mf (defaults, column 0) too?
    let ct = SWEEP_CASES.len() - 1;
    let mut feasible = 0;
    let mut missed = Vec::new();
    for (row, chunk) in out.chunks(per_row).enumerate() {
        let (name, a, _, _) = &jobs[row * per_row];
        if chunk[ct].diverged || chunk[ct].max >= 0.005 {
            continue;
        }
        feasible += 1;
        if chunk[0].diverged || chunk[0].max >= 0.005 {
            missed.push(format!(
                "{} at {a} kg·m² ({:.4} rad, computed torque {:.5})",
                name.trim_start_matches("published-"),
                chunk[0].max,
                chunk[ct].max
            ));
        }
    }
    md.push_str(&format!(
        "\nWhere computed torque with the true model is under 0.005 rad ({feasible} of {} cases), mf with its defaults is too in {} of them{}",
        out.len() / per_row,
        feasible - missed.len(),
        if missed.is_empty() {
            ".\n".to_string()
        } else {
            format!("; not in: {}.\n", missed.join("; "))
        }
    ));
    md.push_str(
        "\nEach cell is one run from the reference's start, exact for that run. A start a nanoradian \
         away can move mf's figure, most on the bare arms; computed torque's does not move. \
         `monitor sim --starts N SCENARIO` runs a scenario from N such starts and prints the spread \
         (docs/arms.md, \"Where the defaults track worst\").\n",
    );
    Ok(md)
}

/// `p` relative to `base`, for links in RESULTS.md.
pub(crate) fn pathdiff(p: &Path, base: &Path) -> String {
    scenario::relative_path(p, base)
        .to_string_lossy()
        .into_owned()
}
