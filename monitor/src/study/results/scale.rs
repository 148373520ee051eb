//! The scale sweep of RESULTS.md: the same arms in other units. Multiplying every mass,
//! inertia, armature, damping, friction and effort rating by s (`[plant] mass_scale`) leaves
//! the motion under τ·s unchanged, so a controller without a model should track a 0.6 kg
//! desktop arm and a 300 kg industrial one alike, with the same defaults. The scaled arms are
//! made here, in code: each published arm's scenario (armature 0.1, so 0.1·s once scaled) and
//! the paper's arm (its nominal scenario, the controller at its defaults).

use super::*;

/// The scales of the sweep.
pub const SCALES: [f64; 6] = [0.001, 0.01, 0.1, 1.0, 10.0, 100.0];

/// The schemes of the sweep, each with its defaults.
pub const SCALE_SCHEMES: [&str; 5] = ["mf", "pid", "adrc", "tdc", "computed-torque"];

/// The arms of the sweep: the published arms' scenarios and the paper's arm.
pub const SCALE_ARMS: [&str; 7] = [
    "published-franka_panda",
    "published-ur5",
    "published-ur10",
    "published-kinova_j2s6s200",
    "published-unitree_z1",
    "published-xarm7",
    "paper-nominal-noisefree",
];

/// The q noise of the sweep's noisy half, RMS rad (white; q̇ clean).
pub const SCALE_Q_NOISE_RAD: f64 = 0.001;

/// The scale-invariance bound: max |e| at s within 1.5 × its s = 1 figure + 0.0005 rad.
pub fn within_scale_bound(at_s: f64, at_1: f64) -> bool {
    at_s.is_finite() && at_s <= 1.5 * at_1 + 0.0005
}

/// `arm` (a scenario name under `dir`) scaled by `s` under `scheme` with its defaults and q
/// noise `noise` (RMS rad; None: noise-free), judged after 1 s: the file as the sweep runs it.
pub fn scaled_scenario(
    dir: &Path,
    arm: &str,
    s: f64,
    scheme: &str,
    noise: Option<f64>,
) -> Result<(std::path::PathBuf, Scenario), StudyError> {
    let path = dir.join(format!("{arm}.toml"));
    let mut file = Scenario::load(&path)?;
    // every controller setting at its default, but the scheme
    let scheme = Scheme::ALL
        .iter()
        .copied()
        .find(|k| k.name() == scheme)
        .ok_or_else(|| ConfigError::new(&path, format!("no scheme {scheme:?}")))?;
    file.controller = ControllerConfig::default().with_scheme(scheme);
    file.plant.mass_scale = Some(s);
    file.judge_after_s = 1.0;
    if let Some(rms) = noise {
        file.plant.noise.q = white_q_noise(rms, file.trajectory.joints.len());
    }
    Ok((path, file))
}

/// The scale section: every arm × scale × scheme × noise in lockstep (seed 1).
pub fn scale_section(dir: &Path) -> Result<String, StudyError> {
    let jobs = scale_jobs(dir)?;
    let out: Vec<ArmOutcome> = par_map(&jobs, |j| run_arm_case(&j.path, j.file.clone()))
        .into_iter()
        .collect::<Result<_, _>>()?;
    let runs = ScaleRuns { jobs, out };
    let mut md = scale_table(&runs);
    md.push_str(&against_baselines(&runs));
    md.push_str(&first_second(&runs));
    Ok(md)
}

/// One case of the sweep: an arm, its q noise, a scheme and a scale, as a scenario.
struct Job {
    arm: &'static str,
    noise: Option<f64>,
    scheme: &'static str,
    s: f64,
    path: std::path::PathBuf,
    file: Scenario,
}

/// Every case of the sweep, arm by arm, noise, scheme, then scale.
fn scale_jobs(dir: &Path) -> Result<Vec<Job>, StudyError> {
    let mut jobs = Vec::new();
    for arm in SCALE_ARMS {
        for noise in [None, Some(SCALE_Q_NOISE_RAD)] {
            for scheme in SCALE_SCHEMES {
                for s in SCALES {
                    let (path, file) = scaled_scenario(dir, arm, s, scheme, noise)?;
                    jobs.push(Job {
                        arm,
                        noise,
                        scheme,
                        s,
                        path,
                        file,
                    });
                }
            }
        }
    }
    Ok(jobs)
}

/// The sweep's cases and their outcomes, in the same order.
struct ScaleRuns {
    jobs: Vec<Job>,
    out: Vec<ArmOutcome>,
}

impl ScaleRuns {
    fn at(&self, arm: &str, noise: Option<f64>, scheme: &str, s: f64) -> Option<&ArmOutcome> {
        self.jobs
            .iter()
            .zip(&self.out)
            .find(|(j, _)| j.arm == arm && j.noise == noise && j.scheme == scheme && j.s == s)
            .map(|(_, o)| o)
    }
}

fn noise_cell(n: Option<f64>) -> String {
    match n {
        None => "none".to_string(),
        Some(v) => format!("{} mrad", v * 1e3),
    }
}

/// The table (arm × noise × scheme, a column per scale) and its findings on scale invariance
/// and divergence.
fn scale_table(runs: &ScaleRuns) -> String {
    let mut md = String::from(
        "\n## The same arms at every scale (lockstep, seed 1)\n\n\
Each arm with every mass, inertia, armature, damping, friction and effort rating multiplied by s (`[plant] mass_scale`, \
made in code from the scenarios named), and every controller at its defaults: the same arm in other units, which moves \
exactly as the original under τ·s. The published arms carry armature 0.1 (0.1·s once scaled); the paper's arm is its \
nominal scenario with the controller's defaults. Each cell: the worst joint's max |e| after 1 s, rad; † diverged. \
For mf, **bold** marks a cell over 1.5 × its s = 1 figure + 0.0005 rad. Noise: none, or 1 mrad RMS of white noise on q \
(q̇ clean).\n\n| arm | q noise | controller |",
    );
    for s in SCALES {
        md.push_str(&format!(" s = {s} |"));
    }
    md.push_str("\n|---|---|---|");
    md.push_str(&"---|".repeat(SCALES.len()));
    md.push('\n');
    let mut violations = Vec::new();
    let mut diverged = Vec::new();
    for arm in SCALE_ARMS {
        for noise in [None, Some(SCALE_Q_NOISE_RAD)] {
            for scheme in SCALE_SCHEMES {
                md.push_str(&format!(
                    "| {} | {} | {scheme} |",
                    arm.trim_start_matches("published-"),
                    noise_cell(noise)
                ));
                let one = runs.at(arm, noise, scheme, 1.0).map_or(f64::NAN, |o| o.max);
                for s in SCALES {
                    let Some(o) = runs.at(arm, noise, scheme, s) else {
                        md.push_str(" - |");
                        continue;
                    };
                    let mut v = format!("{:.5}", o.max);
                    if o.diverged {
                        v.push_str(" †");
                        diverged.push(format!("{arm} {scheme} s = {s} ({})", noise_cell(noise)));
                    }
                    if scheme == "mf" && !within_scale_bound(o.max, one) {
                        violations.push(format!(
                            "{arm} at s = {s} ({}): {:.5} against {:.5} at s = 1",
                            noise_cell(noise),
                            o.max,
                            one
                        ));
                        md.push_str(&format!(" **{v}** |"));
                    } else {
                        md.push_str(&format!(" {v} |"));
                    }
                }
                md.push('\n');
            }
        }
    }
    let mf_cases = SCALE_ARMS.len() * 2 * SCALES.len();
    md.push_str(&format!(
        "\n- Scale invariance (mf): {} of {mf_cases} cases within 1.5 × the arm's s = 1 figure + 0.0005 rad{}\n",
        mf_cases - violations.len(),
        if violations.is_empty() {
            ".".to_string()
        } else {
            format!("; not: {}.", violations.join("; "))
        }
    ));
    md.push_str(&format!(
        "- Diverged: {}.\n",
        if diverged.is_empty() {
            "none".to_string()
        } else {
            diverged.join("; ")
        }
    ));
    md
}

/// mf against pid and adrc on RMS e, case by case.
fn against_baselines(runs: &ScaleRuns) -> String {
    let mut lose = Vec::new();
    let mut cases = 0;
    for arm in SCALE_ARMS {
        for noise in [None, Some(SCALE_Q_NOISE_RAD)] {
            for s in SCALES {
                let Some(mine) = runs.at(arm, noise, "mf", s) else {
                    continue;
                };
                cases += 1;
                let rms = |o: &ArmOutcome| if o.diverged { f64::INFINITY } else { o.rms };
                let better: Vec<String> = ["pid", "adrc"]
                    .iter()
                    .filter_map(|b| runs.at(arm, noise, b, s).map(|o| (b, o)))
                    .filter(|(_, o)| rms(o) < rms(mine))
                    .map(|(b, o)| format!("{b} {:.6}", o.rms))
                    .collect();
                if !better.is_empty() {
                    lose.push(format!(
                        "{} s = {s} ({}): mf {:.6} against {}",
                        arm.trim_start_matches("published-"),
                        noise_cell(noise),
                        mine.rms,
                        better.join(", ")
                    ));
                }
            }
        }
    }
    format!(
        "- Against pid and adrc with the same found scale: mf has the lowest RMS e in {} of {cases} cases{}\n",
        cases - lose.len(),
        if lose.is_empty() {
            ".".to_string()
        } else {
            format!("; where it does not: {}.", lose.join("; "))
        }
    )
}

/// The first second, where nothing is known yet: mf's worst error, saturation and
/// commissioning length over every case.
fn first_second(runs: &ScaleRuns) -> String {
    let mf: Vec<(&Job, &ArmOutcome)> = runs
        .jobs
        .iter()
        .zip(&runs.out)
        .filter(|(j, _)| j.scheme == "mf")
        .collect();
    let worst_first = mf
        .iter()
        .max_by(|a, b| a.1.first_max.total_cmp(&b.1.first_max));
    let worst_sat = mf.iter().map(|(_, o)| o.first_saturated).max().unwrap_or(0);
    let comm = mf.iter().map(|(_, o)| o.commissioning);
    let (cmin, cmax) = comm.fold((usize::MAX, 0), |(lo, hi), c| (lo.min(c), hi.max(c)));
    let Some((j, o)) = worst_first else {
        return String::new();
    };
    format!(
        "- The first second (mf, every case): max |e| at most {:.4} rad ({} at s = {}, {}), at most {worst_sat} saturated cycles; commissioning took {cmin}–{cmax} cycles.\n",
        o.first_max,
        j.arm.trim_start_matches("published-"),
        j.s,
        noise_cell(j.noise)
    )
}
