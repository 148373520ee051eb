//! The switch sweep of RESULTS.md: every ordered pair of schemes (a, b), the run starting in a
//! with its defaults, switching to b at 1 s and back to a at 1.5 s by the timeline. A switch
//! starts from the M̄ in force, N̄ restarting bumplessly, so no pair should kick the arm. The
//! arms are the paper's payload scenario and the published arms' scenarios (armature 0.1).

use super::*;

/// The schemes whose pairs are swept.
pub const SWITCH_SCHEMES: [&str; 6] = ["mf", "pid", "adrc", "tdc", "fd", "computed-torque"];

/// The arms of the sweep.
pub const SWITCH_ARMS: [&str; 7] = [
    "paper-payload-noisefree",
    "published-franka_panda",
    "published-ur5",
    "published-ur10",
    "published-kinova_j2s6s200",
    "published-unitree_z1",
    "published-xarm7",
];

/// A pair is kept within these: max |e| after `judge_after_s`, rad, and saturated cycles.
pub const SWITCH_MAX_RAD: f64 = 0.05;
pub const SWITCH_MAX_SATURATED: usize = 20;

/// `arm` (a scenario under `dir`) in scheme `a` at its defaults, switching to `b` at 1 s and
/// back to `a` at 1.5 s: the file as the sweep runs it.
pub fn switching_scenario(
    dir: &Path,
    arm: &str,
    a: &str,
    b: &str,
) -> Result<(std::path::PathBuf, Scenario), StudyError> {
    let (path, mut file) = scaled_scenario(dir, arm, 1.0, a, None)?;
    file.plant.mass_scale = None;
    file.judge_after_s = Scenario::load(&path)?.judge_after_s;
    for (t, name) in [(1.0, b), (1.5, a)] {
        let settings: toml::Table = toml::from_str(&format!("scheme = \"{name}\""))
            .map_err(|e| ConfigError::new(&path, e.to_string()))?;
        file.timeline.push(scenario::TimelineEntry {
            t,
            set: Default::default(),
            controller: Some(settings),
        });
    }
    file.timeline.sort_by(|x, y| x.t.total_cmp(&y.t));
    Ok((path, file))
}

/// The switch section: every arm × ordered pair in lockstep (seed 1, noise-free).
pub fn switch_section(dir: &Path) -> Result<String, StudyError> {
    let mut jobs = Vec::new();
    for arm in SWITCH_ARMS {
        for a in SWITCH_SCHEMES {
            for b in SWITCH_SCHEMES.iter().filter(|b| **b != a) {
                let (path, file) = switching_scenario(dir, arm, a, b)?;
                jobs.push((arm, a, *b, path, file));
            }
        }
    }
    let out: Vec<ArmOutcome> = par_map(&jobs, |(_, _, _, p, f)| run_arm_case(p, f.clone()))
        .into_iter()
        .collect::<Result<_, _>>()?;
    let mut md = String::from(
        "\n## Every switch between schemes (lockstep, seed 1, noise-free)\n\n\
Each run starts in scheme a with its defaults (commissioning included), switches to b at 1 s and back to a at 1.5 s \
by its timeline (`controller = { scheme = … }`, no other setting). A switch starts from the M̄ in force and restarts N̄ \
so that the command does not jump. The paper's arm runs its payload scenario (the payload changes at 2 s and 5 s); \
the published arms their scenarios, armature 0.1. Each cell: the worst joint's max |e| after `judge_after_s`, rad, \
and the saturated cycles where there are any; **bold**: over 0.05 rad or over 20 saturated cycles, † diverged. \
The live processes compute the same rows with the switches at the k they acknowledge \
(`tests/tests/settings.rs`, `switches_to_tdc_and_adrc_and_back_run_live_as_in_lockstep_on_two_arms`).\n\n\
| a → b → a |",
    );
    for arm in SWITCH_ARMS {
        md.push_str(&format!(" {} |", arm.trim_start_matches("published-")));
    }
    md.push_str("\n|---|");
    md.push_str(&"---|".repeat(SWITCH_ARMS.len()));
    md.push('\n');
    let mut over = Vec::new();
    let mut kept = vec![0usize; SWITCH_ARMS.len()];
    for a in SWITCH_SCHEMES {
        for b in SWITCH_SCHEMES.iter().filter(|b| **b != a) {
            md.push_str(&format!("| {a} → {b} → {a} |"));
            for (i, arm) in SWITCH_ARMS.iter().enumerate() {
                let o = jobs
                    .iter()
                    .zip(&out)
                    .find(|(j, _)| j.0 == *arm && j.1 == a && j.2 == *b)
                    .map(|(_, o)| o);
                let Some(o) = o else {
                    md.push_str(" - |");
                    continue;
                };
                let mut v = format!("{:.4}", o.max);
                if o.saturated > 0 {
                    v.push_str(&format!(", {} sat", o.saturated));
                }
                if o.diverged {
                    v.push_str(" †");
                }
                let bad =
                    o.diverged || o.max >= SWITCH_MAX_RAD || o.saturated > SWITCH_MAX_SATURATED;
                if bad {
                    over.push(format!(
                        "{a} → {b} → {a} on {} ({:.4} rad, {} saturated)",
                        arm.trim_start_matches("published-"),
                        o.max,
                        o.saturated
                    ));
                    md.push_str(&format!(" **{v}** |"));
                } else {
                    kept[i] += 1;
                    md.push_str(&format!(" {v} |"));
                }
            }
            md.push('\n');
        }
    }
    let pairs = SWITCH_SCHEMES.len() * (SWITCH_SCHEMES.len() - 1);
    let all: Vec<&str> = SWITCH_ARMS
        .iter()
        .zip(&kept)
        .filter(|(_, k)| **k == pairs)
        .map(|(a, _)| a.trim_start_matches("published-"))
        .collect();
    md.push_str(&format!(
        "\n- Every one of the {pairs} pairs within 0.05 rad and 20 saturated cycles on: {}.\n",
        if all.is_empty() {
            "no arm".to_string()
        } else {
            all.join(", ")
        }
    ));
    md.push_str(&format!(
        "- Over the bounds: {}.\n",
        if over.is_empty() {
            "none".to_string()
        } else {
            over.join("; ")
        }
    ));
    Ok(md)
}
