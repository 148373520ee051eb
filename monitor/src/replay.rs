//! `monitor replay`: every recorded sample through the controller library (the same
//! `controller::Session` the controller process drives), and every recorded command compared
//! with the one the library computes, bit for bit.
//!
//! The process calls `control()` once per batch of samples it read, for the newest; the cycles at
//! which it did are those with a recorded command or telemetry, so the replay calls it at exactly
//! those samples (a skipped sample is observed without a command, as in the process). A recording
//! that cannot be replayed exactly says why instead of comparing: it starts after the plant's
//! k = 0 (an attach to a running loop), or samples are missing from it (the monitor fell behind).
//!
//! Samples the controller itself never saw (its 64-sample queue overflowed during a stall: the
//! oldest are dropped) are skipped: the telemetry of the next answered cycle says how many were
//! lost (`lost`) and how many it received after that gap (`after_gap`), which places the gap.
//! (It is not always at the start of the span: a controller stopped between observing a sample
//! and answering it saw that sample, then the gap.)

use crate::recording::{CommandRec, Recording};
use controller::session::{self, ControllerScenario};
use controller::{wire, Session};
use scenario::Trajectory;
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

/// One differing torque.
#[derive(Debug, Clone, PartialEq)]
pub struct Diff {
    pub k: u64,
    pub joint: usize,
    pub recorded: Option<f64>,
    pub replayed: f64,
}

/// What a replay found.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReplayReport {
    pub samples: usize,
    /// Cycles at which the controller answered (a command or telemetry was recorded).
    pub controls: usize,
    /// Commands compared.
    pub compared: usize,
    /// Commands with at least one differing torque.
    pub differ: usize,
    /// The first differences (at most 10 commands).
    pub first: Vec<Diff>,
    /// Plant restarts the session followed.
    pub restarts: usize,
    /// Recorded samples the controller never received (its queue overflowed), skipped.
    pub unseen: usize,
    /// Why the replay stopped before the end, if it did.
    pub incomplete: Option<String>,
}

impl ReplayReport {
    /// Every command compared and identical, and the recording complete.
    pub fn ok(&self) -> bool {
        self.differ == 0 && self.incomplete.is_none() && self.compared > 0
    }

    pub fn text(&self) -> String {
        let mut s = format!(
            "replay: {} samples ({} the controller never received), {} answered cycles, {} commands compared, {} differ, {} plant restarts\n",
            self.samples, self.unseen, self.controls, self.compared, self.differ, self.restarts
        );
        for d in &self.first {
            s.push_str(&format!(
                "  k = {} joint {}: recorded {} replayed {:e} (bits {} vs {:#018x})\n",
                d.k,
                d.joint + 1,
                d.recorded
                    .map(|v| format!("{v:e}"))
                    .unwrap_or_else(|| "null".into()),
                d.replayed,
                d.recorded
                    .map(|v| format!("{:#018x}", v.to_bits()))
                    .unwrap_or_else(|| "-".into()),
                d.replayed.to_bits()
            ));
        }
        if let Some(w) = &self.incomplete {
            s.push_str(&format!("  incomplete: {w}\n"));
        }
        s.push_str(if self.ok() {
            "replay: identical: the controller is deterministic given its inputs\n"
        } else {
            "replay: NOT identical\n"
        });
        s
    }
}

/// Why a recording could not be replayed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error("the recording stores no scenario: give --scenario FILE")]
    NoScenario,
    #[error(transparent)]
    Config(#[from] scenario::ConfigError),
    #[error("trajectory: {0}")]
    Trajectory(#[from] scenario::trajectory::TrajectoryError),
    #[error(transparent)]
    Build(#[from] session::BuildError),
    #[error("{0} joints: this build drives 1 to {max}", max = protocol::MAX_JOINTS)]
    Joints(usize),
}

/// Replays `rec` with the scenario stored in it, or `scenario` = (path, text) instead.
pub fn replay(
    rec: &Recording,
    scenario: Option<(&Path, &str)>,
) -> Result<ReplayReport, ReplayError> {
    let (path, text) = match scenario {
        Some((p, t)) => (p.to_path_buf(), t.to_string()),
        None => {
            let (p, t) = rec.scenario.clone().ok_or(ReplayError::NoScenario)?;
            (p.into(), t)
        }
    };
    let sc = ControllerScenario::parse(&text, &path)?;
    let traj = Trajectory::new(&sc.trajectory)?;
    let dir = scenario::base_dir(&path);
    let n = traj.joints();
    protocol::with_joints!(n, N => {
        let (c, sched) = session::build::<N>(&sc, &traj, &dir)?;
        Ok(run(Session::new(c, sched, true), rec))
    }, else Err(ReplayError::Joints(n)))
}

/// (run index, k) of each item: the run index grows whenever k does not (a new plant).
fn keyed<T>(items: &[T], k_of: impl Fn(&T) -> u64) -> Vec<((usize, u64), &T)> {
    let (mut run, mut last) = (0usize, None::<u64>);
    items
        .iter()
        .map(|x| {
            let k = k_of(x);
            if last.is_some_and(|l| k <= l) {
                run += 1;
            }
            last = Some(k);
            ((run, k), x)
        })
        .collect()
}

/// Drives `s` with the recording's samples.
pub fn run<const N: usize>(mut s: Session<N>, rec: &Recording) -> ReplayReport {
    let mut r = ReplayReport::default();
    let cmds: HashMap<(usize, u64), &CommandRec> =
        keyed(&rec.commands, |c| c.k).into_iter().collect();
    // Answered cycles with (samples lost since the previous one, samples received since that
    // gap); (0, 0) when only the command was recorded.
    let mut answered: BTreeMap<(usize, u64), (u32, u32)> =
        cmds.keys().map(|k| (*k, (0, 0))).collect();
    for (key, t) in keyed(&rec.telemetry, |t| t.k) {
        answered.insert(key, (t.lost, t.after_gap));
    }
    let mut prev: Option<u64> = None;
    let mut run_ix = 0usize;
    for sr in &rec.samples {
        match prev {
            None if sr.k != 0 => {
                r.incomplete = Some(format!(
                    "the recording starts at k = {}, not at the plant's first sample (k = 0): \
                     the controller's state before it is unknown",
                    sr.k
                ));
                break;
            }
            Some(p) if sr.k <= p => {
                if sr.k != 0 {
                    r.incomplete = Some(format!("a new plant run starts at k = {}, not 0", sr.k));
                    break;
                }
                run_ix += 1;
                r.restarts += 1;
            }
            Some(p) if sr.k != p + 1 => {
                r.incomplete = Some(format!(
                    "samples k = {}..{} are missing from the recording (the monitor fell behind)",
                    p + 1,
                    sr.k - 1
                ));
                break;
            }
            _ => {}
        }
        prev = Some(sr.k);
        // Did the controller see this sample? Not if it is among the `lost` samples just before
        // the last `after_gap` of the next answered cycle's batch.
        let key = (run_ix, sr.k);
        let next = answered.range(key..(run_ix, u64::MAX)).next();
        if let Some((&(_, ka), &(lost, after))) = next {
            let resume = (ka + 1).saturating_sub(after as u64);
            if lost > 0 && sr.k < resume && sr.k >= resume.saturating_sub(lost as u64) {
                r.unseen += 1;
                continue;
            }
        }
        let obs = match wire::observation::<N>(&sr.to_sample()) {
            Ok(o) => o,
            Err(e) => {
                r.incomplete = Some(format!("sample k = {}: {e}", sr.k));
                break;
            }
        };
        s.take(&obs, sr.flags);
        r.samples += 1;
        if !answered.contains_key(&key) {
            continue;
        }
        let out = s.control();
        r.controls += 1;
        let Some(c) = cmds.get(&key) else { continue };
        r.compared += 1;
        let mut bad = false;
        for j in 0..N {
            let rec_v = c.tau.get(j).copied().flatten();
            if rec_v.map(f64::to_bits) != Some(out.tau[j].to_bits()) {
                bad = true;
                if r.differ < 10 {
                    r.first.push(Diff {
                        k: sr.k,
                        joint: j,
                        recorded: rec_v,
                        replayed: out.tau[j],
                    });
                }
            }
        }
        r.differ += bad as usize;
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recording::{SampleRec, TelemetryRec};
    use controller::{Controller, ControllerConfig};
    use protocol::{Command, Sample};
    use scenario::trajectory::TrajectoryConfig;

    /// A fresh session of the 2-joint controller with the `[controller]` TOML given.
    fn session(controller_toml: &str) -> Session<2> {
        let traj = Trajectory::new(&TrajectoryConfig::default()).unwrap();
        let cfg: ControllerConfig = toml::from_str(controller_toml).unwrap();
        Session::new(
            Controller::<2>::new(&cfg, &traj, 1e-3, None).unwrap(),
            None,
            true,
        )
    }

    /// Sample k of a smooth synthetic stream.
    fn sample(k: u64) -> Sample {
        let t = k as f64 * 1e-3;
        let mut x = Sample {
            k,
            n: 2,
            ..Sample::default()
        };
        x.q[..2].copy_from_slice(&[1.5 + (7.0 * t).sin(), 2.0 - t]);
        x.tau[..2].copy_from_slice(&[(3.0 * t).cos(), 0.5]);
        x
    }

    /// The process answers its newest sample: telemetry, and the command unless it is lost.
    fn answer(s: &mut Session<2>, rec: &mut Recording, keep_command: bool) {
        let out = s.control();
        rec.telemetry.push(TelemetryRec::of(&wire::telemetry(
            &out,
            &Default::default(),
        )));
        if keep_command {
            let c: Command = wire::command(&out, &Default::default());
            rec.commands.push(CommandRec::of(&c));
        }
    }

    /// A recording made the way the process makes one: batches of samples, the newest answered.
    fn recorded(batches: &[u64], skip_cmd_at: Option<u64>) -> Recording {
        let mut s = session("window_s = 0.05");
        let mut rec = Recording::default();
        let mut k = 0u64;
        for (b, &len) in batches.iter().cycle().take(400).enumerate() {
            for _ in 0..len {
                let mut smp = sample(k);
                if b == 40 {
                    smp.q[0] = f64::NAN; // a bad sample, recorded as null
                }
                rec.samples.push(SampleRec::of(&smp));
                s.take(&wire::observation::<2>(&smp).unwrap(), 0);
                k += 1;
            }
            answer(&mut s, &mut rec, skip_cmd_at != Some(k - 1));
        }
        rec
    }

    fn replay_with(rec: &Recording, controller_toml: &str) -> ReplayReport {
        run(session(controller_toml), rec)
    }

    #[test]
    fn a_faithful_recording_replays_identically_even_with_backlogs() {
        // batches of 1, 3 and 2 samples: the controller answers only the newest of each
        let rec = recorded(&[1, 3, 2, 1], None);
        let r = replay_with(&rec, "window_s = 0.05");
        assert!(r.ok(), "{}", r.text());
        assert_eq!((r.compared, r.controls, r.differ), (400, 400, 0));
        assert_eq!(r.samples, rec.samples.len());
    }

    #[test]
    fn samples_the_controller_never_received_are_skipped_as_it_skipped_them() {
        // The process: 300 cycles answered one by one, then a stall of 500 samples of which its
        // 64-sample queue kept the newest 64, then one by one again.
        let mut s = session("window_s = 0.05");
        let mut rec = Recording::default();
        for k in 0..1200u64 {
            rec.samples.push(SampleRec::of(&sample(k)));
            let stalled = (300..800).contains(&k);
            // k = 300 was read before the stop (and answered only after it); 301..735 were
            // dropped from the controller's queue
            if stalled && k != 300 && k < 800 - 64 {
                continue;
            }
            s.take(&wire::observation::<2>(&sample(k)).unwrap(), 0);
            if !stalled || k == 799 {
                answer(&mut s, &mut rec, true);
            }
        }
        let t799 = rec.telemetry.iter().find(|t| t.k == 799).unwrap();
        assert_eq!((t799.lost, t799.after_gap), (435, 64));
        let r = replay_with(&rec, "window_s = 0.05");
        assert!(r.ok(), "{}", r.text());
        assert_eq!((r.unseen, r.compared), (435, 300 + 1 + 400));
    }

    #[test]
    fn another_controller_or_a_lost_command_or_sample_is_reported() {
        let rec = recorded(&[1, 2], None);
        let r = replay_with(&rec, "window_s = 0.06");
        assert!(
            !r.ok() && r.differ > 0 && !r.first.is_empty(),
            "{}",
            r.text()
        );
        // a command the monitor lost (its telemetry says the cycle was answered): that cycle is
        // not compared, and nothing else changes
        let rec = recorded(&[1, 2], Some(9));
        let r = replay_with(&rec, "window_s = 0.05");
        assert!(r.ok(), "{}", r.text());
        assert_eq!(r.compared, 399);
        // a missing sample: incomplete, not "identical"
        let mut rec = recorded(&[1], None);
        rec.samples.remove(100);
        let r = replay_with(&rec, "window_s = 0.05");
        assert!(!r.ok());
        assert!(
            r.incomplete.as_deref().unwrap().contains("k = 100..100"),
            "{}",
            r.text()
        );
        // joined mid-run
        let mut rec = recorded(&[1], None);
        rec.samples.drain(..5);
        assert!(replay_with(&rec, "window_s = 0.05")
            .incomplete
            .unwrap()
            .contains("starts at k = 5"));
    }
}
