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
//! Controller settings changes (`controller set`, the timeline's `controller = { … }`) are
//! installed at the k the controller installed them, from the recording's
//! `/ramp/settings_changes`. A recording whose telemetry flags a switch that it holds no change
//! for (made before that channel existed, or by a monitor that attached after the switch) is
//! replayed up to that switch and says so.
//!
//! Samples the controller itself never saw (its 64-sample queue overflowed during a stall: the
//! oldest are dropped) are skipped: the telemetry of the next answered cycle says how many were
//! lost (`lost`) and how many it received after that gap (`after_gap`), which places the gap.
//! (It is not always at the start of the span: a controller stopped between observing a sample
//! and answering it saw that sample, then the gap.) A span holds one gap: before it takes a
//! sample that opens a second, the process answers its newest one
//! ([`controller::Session::opens_second_gap`]).

use crate::recording::{Message, Reader, RecordingError};
use controller::session::{self, ControllerScenario};
use controller::{wire, Session};
use protocol::MAX_JOINTS;
use scenario::Trajectory;
use std::collections::BTreeMap;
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
    /// Controller settings changes installed at their k.
    pub settings_changes: usize,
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
            "replay: {} samples ({} the controller never received), {} answered cycles, {} commands compared, {} differ, {} plant restarts, {} settings changes\n",
            self.samples, self.unseen, self.controls, self.compared, self.differ, self.restarts, self.settings_changes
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
    #[error(transparent)]
    Recording(#[from] RecordingError),
    #[error("the recording cannot be followed from k = 0: {0}")]
    NotFollowable(String),
}

/// Replays the recording at `path` with the scenario stored in it, or `scenario` = (path,
/// text) instead. The file is read twice, streaming: once for the index of answered cycles and
/// the scenario, once to drive the controller.
pub fn replay(file: &Path, scenario: Option<(&Path, &str)>) -> Result<ReplayReport, ReplayError> {
    let mut rd = Reader::open(file)?;
    let idx = Index::build(rd.by_ref())?;
    let (path, text) = match scenario {
        Some((p, t)) => (p.to_path_buf(), t.to_string()),
        None => {
            let (p, t) = rd.scenario.take().ok_or(ReplayError::NoScenario)?;
            (p.into(), t)
        }
    };
    let sc = ControllerScenario::parse(&text, &path)?;
    let traj = Trajectory::new(&sc.trajectory)?;
    let dir = scenario::base_dir(&path);
    let n = traj.joints();
    let second = Reader::open(file)?;
    protocol::with_joints!(n, N => {
        let (c, sched) = session::build::<N>(&sc, &traj, &dir)?;
        Ok(drive(Session::new(c, sched, true), &idx, second))
    }, else Err(ReplayError::Joints(n)))
}

/// Replays in-memory messages (in the order the monitor received them) through `s`.
pub fn run<const N: usize>(s: Session<N>, msgs: &[Message]) -> ReplayReport {
    let all = || msgs.iter().cloned().map(Ok);
    match Index::build(all()) {
        Ok(idx) => drive(s, &idx, all()),
        Err(e) => ReplayReport {
            incomplete: Some(e.to_string()),
            ..Default::default()
        },
    }
}

/// The run a stream's message belongs to: a new one whenever k does not grow (a new plant).
#[derive(Default)]
struct RunOf {
    run: usize,
    last: Option<u64>,
}

impl RunOf {
    fn key(&mut self, k: u64) -> (usize, u64) {
        if self.last.is_some_and(|l| k <= l) {
            self.run += 1;
        }
        self.last = Some(k);
        (self.run, k)
    }
}

/// What the first pass learns: which cycles the controller answered (one bit per cycle and
/// run), and, for the few answered after a gap, (samples lost, samples received since).
#[derive(Default)]
struct Index {
    answered: Vec<Vec<u64>>,
    gaps: BTreeMap<(usize, u64), (u32, u32)>,
    /// (run, k) → the TOML of the settings change that holds from sample k.
    settings: BTreeMap<(usize, u64), String>,
    /// The first switch the telemetry flags with no recorded change at or before it.
    missing_settings: Option<(usize, u64)>,
}

impl Index {
    fn build(
        msgs: impl Iterator<Item = Result<Message, RecordingError>>,
    ) -> Result<Self, RecordingError> {
        let mut ix = Index::default();
        let (mut cmd_run, mut tel_run) = (RunOf::default(), RunOf::default());
        let mut sample_run = RunOf::default();
        let mut flagged = Vec::new();
        for m in msgs {
            match m? {
                Message::Command(c) => ix.set(cmd_run.key(c.k)),
                Message::Telemetry(t) => {
                    let key = tel_run.key(t.k);
                    ix.set(key);
                    if t.lost > 0 {
                        ix.gaps.insert(key, (t.lost, t.after_gap));
                    }
                    if t.flags & protocol::flags::SETTINGS_CHANGE != 0 {
                        flagged.push(key);
                    }
                }
                Message::Sample(x) => {
                    sample_run.key(x.k);
                }
                // published a few cycles after its k: it belongs to the plant run of the
                // samples around it
                Message::SettingsChange(c) => {
                    ix.settings.insert((sample_run.run, c.k), c.text);
                }
                _ => {}
            }
        }
        // every flagged switch needs a change at or before it, after the previous switch
        let mut after: Option<(usize, u64)> = None;
        for key in flagged {
            let from = after.map_or((key.0, 0), |a| {
                if a.0 == key.0 {
                    (a.0, a.1 + 1)
                } else {
                    (key.0, 0)
                }
            });
            if ix.settings.range(from..=key).next().is_none() {
                ix.missing_settings = Some(key);
                break;
            }
            after = Some(key);
        }
        Ok(ix)
    }

    fn set(&mut self, (run, k): (usize, u64)) {
        if self.answered.len() <= run {
            self.answered.resize_with(run + 1, Vec::new);
        }
        let bits = &mut self.answered[run];
        let w = (k / 64) as usize;
        if bits.len() <= w {
            bits.resize(w + 1, 0);
        }
        bits[w] |= 1 << (k % 64);
    }

    fn is_answered(&self, (run, k): (usize, u64)) -> bool {
        self.answered
            .get(run)
            .and_then(|b| b.get((k / 64) as usize))
            .is_some_and(|w| w & (1 << (k % 64)) != 0)
    }

    /// The first answered cycle ≥ k of the run.
    fn next_answered(&self, (run, k): (usize, u64)) -> Option<u64> {
        let bits = self.answered.get(run)?;
        let mut w = (k / 64) as usize;
        let mut word = *bits.get(w)? & (!0u64 << (k % 64));
        loop {
            if word != 0 {
                return Some(w as u64 * 64 + word.trailing_zeros() as u64);
            }
            w += 1;
            word = *bits.get(w)?;
        }
    }

    /// Did the controller miss sample k? It did if k is among the `lost` samples just before
    /// the last `after_gap` of the next answered cycle's batch.
    fn unseen(&self, (run, k): (usize, u64)) -> bool {
        let Some(ka) = self.next_answered((run, k)) else {
            return false;
        };
        let Some(&(lost, after)) = self.gaps.get(&(run, ka)) else {
            return false;
        };
        let resume = (ka + 1).saturating_sub(after as u64);
        k < resume && k >= resume.saturating_sub(lost as u64)
    }
}

/// Commands and replayed torques waiting for their partner: a command can precede its
/// sample in the file (the monitor drains the streams in turn), so both sides wait. Entries
/// further than this many cycles behind the newest sample are dropped (their partner will not
/// come: a command whose sample was lost, a torque whose command was), which bounds memory.
const PENDING_CYCLES: u64 = 10_000;

/// Replayed torques and recorded commands waiting for their partner, by (run, k).
struct Pending<const N: usize> {
    replayed: BTreeMap<(usize, u64), [f64; N]>,
    recorded: BTreeMap<(usize, u64), [Option<f64>; MAX_JOINTS]>,
}

impl<const N: usize> Pending<N> {
    fn new() -> Self {
        Self {
            replayed: BTreeMap::new(),
            recorded: BTreeMap::new(),
        }
    }

    /// A recorded command: compared with its replayed torque, or kept until that comes.
    fn command(&mut self, r: &mut ReplayReport, key: (usize, u64), k: u64, tau: &[f64]) {
        let mut rec = [None; MAX_JOINTS];
        for (d, v) in rec.iter_mut().zip(tau) {
            *d = Some(*v);
        }
        match self.replayed.remove(&key) {
            Some(out) => r.compare(k, &rec, &out),
            None => {
                self.recorded.insert(key, rec);
            }
        }
    }

    /// A replayed torque: compared with its recorded command, or kept until that comes; then
    /// what waits longer than [`PENDING_CYCLES`] behind `key`, which will never be matched, goes.
    fn torque(&mut self, r: &mut ReplayReport, key: (usize, u64), k: u64, out: [f64; N]) {
        match self.recorded.remove(&key) {
            Some(rec) => r.compare(k, &rec, &out),
            None => {
                self.replayed.insert(key, out);
            }
        }
        let old = (key.0, key.1.saturating_sub(PENDING_CYCLES));
        while self
            .replayed
            .first_key_value()
            .is_some_and(|(k, _)| *k < old)
        {
            self.replayed.pop_first();
        }
        while self
            .recorded
            .first_key_value()
            .is_some_and(|(k, _)| *k < old)
        {
            self.recorded.pop_first();
        }
    }
}

impl ReplayReport {
    /// One command compared bit for bit; the first ten differences are kept.
    fn compare<const N: usize>(&mut self, k: u64, rec: &[Option<f64>; MAX_JOINTS], out: &[f64; N]) {
        self.compared += 1;
        let mut bad = false;
        for j in 0..N {
            if rec[j].map(f64::to_bits) != Some(out[j].to_bits()) {
                bad = true;
                if self.differ < 10 {
                    self.first.push(Diff {
                        k,
                        joint: j,
                        recorded: rec[j],
                        replayed: out[j],
                    });
                }
            }
        }
        self.differ += bad as usize;
    }
}

/// Whether sample `k` may follow `prev`: Ok(true) where a new plant run starts at 0, Ok(false)
/// for the next sample, Err(why) where the recording cannot be replayed from here.
fn sample_order(prev: Option<u64>, k: u64) -> Result<bool, String> {
    match prev {
        None if k != 0 => Err(format!(
            "the recording starts at k = {k}, not at the plant's first sample (k = 0): \
             the controller's state before it is unknown"
        )),
        Some(p) if k <= p => {
            if k != 0 {
                return Err(format!("a new plant run starts at k = {k}, not 0"));
            }
            Ok(true)
        }
        Some(p) if k != p + 1 => Err(format!(
            "samples k = {}..{} are missing from the recording (the monitor fell behind)",
            p + 1,
            k - 1
        )),
        _ => Ok(false),
    }
}

/// Installs the settings change recorded at `key`, if any: Ok(true) when one was installed.
fn install_settings<const N: usize>(
    s: &mut Session<N>,
    idx: &Index,
    key: (usize, u64),
    k: u64,
) -> Result<bool, String> {
    if idx.missing_settings == Some(key) {
        return Err(format!(
            "the controller's settings changed at k = {k} and the recording holds no \
             such change (recorded before settings changes were, or by a monitor \
             attached after it): replayed up to there"
        ));
    }
    let Some(text) = idx.settings.get(&key) else {
        return Ok(false);
    };
    toml::from_str::<toml::Table>(text)
        .map_err(|e| e.to_string())
        .and_then(|t| s.reconfigure(&t).map_err(|e| e.to_string()))
        .map_err(|e| format!("the settings change at k = {k}: {e}"))?;
    Ok(true)
}

/// Second pass: drives `s` with the samples, calls `control()` where the process did, and
/// compares each replayed torque with its recorded command.
fn drive<const N: usize>(
    mut s: Session<N>,
    idx: &Index,
    msgs: impl Iterator<Item = Result<Message, RecordingError>>,
) -> ReplayReport {
    let mut r = ReplayReport::default();
    let mut sample_run = RunOf::default();
    let mut cmd_run = RunOf::default();
    let mut pending = Pending::<N>::new();
    let mut prev: Option<u64> = None;
    for m in msgs {
        let m = match m {
            Ok(m) => m,
            Err(e) => {
                r.incomplete = Some(format!("reading the recording: {e}"));
                break;
            }
        };
        match m {
            Message::Command(c) => pending.command(&mut r, cmd_run.key(c.k), c.k, &c.tau),
            Message::Sample(sr) => {
                match sample_order(prev, sr.k) {
                    Ok(restart) => r.restarts += restart as usize,
                    Err(why) => {
                        r.incomplete = Some(why);
                        break;
                    }
                }
                prev = Some(sr.k);
                let key = sample_run.key(sr.k);
                match install_settings(&mut s, idx, key, sr.k) {
                    Ok(installed) => r.settings_changes += installed as usize,
                    Err(why) => {
                        r.incomplete = Some(why);
                        break;
                    }
                }
                if idx.unseen(key) {
                    r.unseen += 1;
                    continue;
                }
                let obs = match wire::observation::<N>(&sr.to_wire()) {
                    Ok(o) => o,
                    Err(e) => {
                        r.incomplete = Some(format!("sample k = {}: {e}", sr.k));
                        break;
                    }
                };
                s.take(&obs, sr.flags);
                r.samples += 1;
                if !idx.is_answered(key) {
                    continue;
                }
                let out = s.control();
                r.controls += 1;
                pending.torque(&mut r, key, sr.k, out.tau);
            }
            _ => {}
        }
    }
    r
}

/// What a live run did that a lockstep must do too to follow it through its misses, read
/// from its recording: the samples its controller never saw and the cycles it answered (as
/// replay drives the controller), the cycles whose command did not reach the plant in time
/// (truth's `MISSED`), and the k at which each parameter and settings change held. With it the
/// lockstep ([`crate::study::lockstep::run_as`]) is the live run, digit for digit, misses
/// included: a stall changes when things happened, never what the code computes.
pub struct AsRun {
    idx: Index,
    /// One bit per cycle: command k did not reach the plant in time.
    missed: Vec<u64>,
    /// The k from which each parameter change held (truth's epoch changed), in order.
    pub param_changes: Vec<u64>,
    /// Cycles the recording holds (truth messages).
    pub cycles: u64,
}

impl AsRun {
    /// Reads the recording at `file`. A recording of more than one plant run, or with cycles
    /// missing, is refused: it cannot be followed from k = 0.
    pub fn read(file: &Path) -> Result<Self, ReplayError> {
        let idx = Index::build(Reader::open(file)?)?;
        let mut missed = Vec::new();
        let mut param_changes = Vec::new();
        let mut epoch = None;
        let mut next = 0u64;
        for m in Reader::open(file)? {
            if let Message::Truth(t) = m? {
                if t.k != next {
                    return Err(ReplayError::NotFollowable(format!(
                        "truth k = {} follows k = {} (a restart, or the monitor fell behind)",
                        t.k,
                        next as i64 - 1
                    )));
                }
                next += 1;
                if t.flags & protocol::flags::MISSED != 0 {
                    set_bit(&mut missed, t.k);
                }
                // a parameter change holds from the first cycle of its epoch
                if epoch.is_some_and(|e| e != t.epoch) {
                    param_changes.push(t.k);
                }
                epoch = Some(t.epoch);
            }
        }
        if idx.missing_settings.is_some() || idx.answered.len() > 1 {
            return Err(ReplayError::NotFollowable(
                "it holds more than one plant run, or a settings change it does not record".into(),
            ));
        }
        Ok(Self {
            idx,
            missed,
            param_changes,
            cycles: next,
        })
    }

    /// The controller saw sample k.
    pub fn seen(&self, k: u64) -> bool {
        !self.idx.unseen((0, k))
    }

    /// The controller answered sample k (it computed a command for it).
    pub fn answered(&self, k: u64) -> bool {
        self.idx.is_answered((0, k))
    }

    /// Command k did not reach the plant by its budget.
    pub fn missed(&self, k: u64) -> bool {
        self.missed
            .get((k / 64) as usize)
            .is_some_and(|w| w & (1 << (k % 64)) != 0)
    }

    /// The TOML of the settings change that holds from sample k, if one does.
    pub fn settings_at(&self, k: u64) -> Option<&str> {
        self.idx.settings.get(&(0, k)).map(String::as_str)
    }
}

fn set_bit(bits: &mut Vec<u64>, k: u64) {
    let w = (k / 64) as usize;
    if bits.len() <= w {
        bits.resize(w + 1, 0);
    }
    bits[w] |= 1 << (k % 64);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::schema::pb;
    use controller::{Controller, ControllerConfig};
    use protocol::{Command, Sample};
    use scenario::trajectory::TrajectoryConfig;

    /// A fresh session of the 2-joint controller with the `[controller]` TOML given.
    fn session(controller_toml: &str) -> Session<2> {
        let traj = Trajectory::new(&TrajectoryConfig::default()).unwrap();
        // the scale given: these synthetic samples do not answer commissioning's probes
        let cfg: ControllerConfig =
            toml::from_str(&format!("initial_m = [1.0, 1.0]\n{controller_toml}")).unwrap();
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
    fn answer(s: &mut Session<2>, rec: &mut Vec<Message>, keep_command: bool) {
        let out = s.control();
        if keep_command {
            let c: Command = wire::command(&out, &Default::default());
            rec.push(Message::Command(pb::Command::of(&c)));
        }
        rec.push(Message::Telemetry(pb::Telemetry::of(&wire::telemetry(
            &out,
            &Default::default(),
        ))));
    }

    fn samples(rec: &[Message]) -> usize {
        rec.iter()
            .filter(|m| matches!(m, Message::Sample(_)))
            .count()
    }

    fn remove_sample(rec: &mut Vec<Message>, k: u64) {
        rec.retain(|m| !matches!(m, Message::Sample(s) if s.k == k));
    }

    /// A recording made the way the process makes one: batches of samples, the newest answered.
    fn recorded(batches: &[u64], skip_cmd_at: Option<u64>) -> Vec<Message> {
        let mut s = session("window_s = 0.05");
        let mut rec = Vec::new();
        let mut k = 0u64;
        for (b, &len) in batches.iter().cycle().take(400).enumerate() {
            for _ in 0..len {
                let mut smp = sample(k);
                if b == 40 {
                    smp.q[0] = f64::NAN; // a bad sample, recorded as null
                }
                rec.push(Message::Sample(pb::Sample::of(&smp)));
                s.take(&wire::observation::<2>(&smp).unwrap(), 0);
                k += 1;
            }
            answer(&mut s, &mut rec, skip_cmd_at != Some(k - 1));
        }
        rec
    }

    fn replay_with(rec: &[Message], controller_toml: &str) -> ReplayReport {
        run(session(controller_toml), rec)
    }

    #[test]
    fn a_faithful_recording_replays_identically_even_with_backlogs() {
        // batches of 1, 3 and 2 samples: the controller answers only the newest of each
        let rec = recorded(&[1, 3, 2, 1], None);
        let r = replay_with(&rec, "window_s = 0.05");
        assert!(r.ok(), "{}", r.text());
        assert_eq!((r.compared, r.controls, r.differ), (400, 400, 0));
        assert_eq!(r.samples, samples(&rec));
    }

    #[test]
    fn samples_the_controller_never_received_are_skipped_as_it_skipped_them() {
        // The process: 300 cycles answered one by one, then a stall of 500 samples of which its
        // 64-sample queue kept the newest 64, then one by one again.
        let mut s = session("window_s = 0.05");
        let mut rec = Vec::new();
        for k in 0..1200u64 {
            rec.push(Message::Sample(pb::Sample::of(&sample(k))));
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
        let t799 = rec
            .iter()
            .find_map(|m| match m {
                Message::Telemetry(t) if t.k == 799 => Some(t.clone()),
                _ => None,
            })
            .unwrap();
        assert_eq!((t799.lost, t799.after_gap), (435, 64));
        let r = replay_with(&rec, "window_s = 0.05");
        assert!(r.ok(), "{}", r.text());
        assert_eq!((r.unseen, r.compared), (435, 300 + 1 + 400));
    }

    #[test]
    fn two_gaps_before_one_command_replay_identically_as_the_process_answers_between_them() {
        // After a stall, one batch of samples 300..=320 of which 301–303 and 308 never reached
        // the controller (a 100 ms host stall left such a pattern live).
        let lost = |k: u64| (301..=303).contains(&k) || k == 308;
        // velocity from the positions: the differentiator steps through each held sample
        const CFG: &str =
            "window_s = 0.05\nvelocity = { source = \"differentiator\", cutoff_hz = 30, zeta = 0.8 }";
        let record = |split: bool| {
            let mut s = session(CFG);
            let mut rec = Vec::new();
            for k in 0..600u64 {
                rec.push(Message::Sample(pb::Sample::of(&sample(k))));
                if lost(k) {
                    continue;
                }
                if split && s.opens_second_gap(k) {
                    answer(&mut s, &mut rec, true);
                }
                s.take(&wire::observation::<2>(&sample(k)).unwrap(), 0);
                if !(300..320).contains(&k) {
                    answer(&mut s, &mut rec, true);
                }
            }
            rec
        };
        let answered = |rec: &[Message]| {
            rec.iter()
                .filter(|m| matches!(m, Message::Telemetry(_)))
                .count()
        };
        let rec = record(true);
        // 0..300, 307 (before 309 opened the second gap), 320, 321..600
        assert_eq!(answered(&rec), 300 + 1 + 1 + 279);
        let r = replay_with(&rec, CFG);
        assert!(r.ok(), "{}", r.text());
        assert_eq!((r.unseen, r.compared, r.differ), (4, 581, 0));
        // answered only at 320, the telemetry's (lost 4, after_gap 12) places all four at
        // 305–308: the replay takes samples the controller never saw, and differs
        let r = replay_with(&record(false), CFG);
        assert_eq!(r.unseen, 4);
        assert!(!r.ok() && r.differ > 0, "{}", r.text());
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
        remove_sample(&mut rec, 100);
        let r = replay_with(&rec, "window_s = 0.05");
        assert!(!r.ok());
        assert!(
            r.incomplete.as_deref().unwrap().contains("k = 100..100"),
            "{}",
            r.text()
        );
        // joined mid-run
        let mut rec = recorded(&[1], None);
        for k in 0..5 {
            remove_sample(&mut rec, k);
        }
        assert!(replay_with(&rec, "window_s = 0.05")
            .incomplete
            .unwrap()
            .contains("starts at k = 5"));
    }

    /// A recording with settings changes as the process makes one: at `at` the cycle installs
    /// `text` (a `controller set`) before observing that sample, and the settings thread
    /// publishes the change a few cycles later, after the samples of k.
    fn recorded_with_changes(changes: &[(u64, &str)], publish: bool) -> Vec<Message> {
        let mut s = session("window_s = 0.05");
        let mut rec = Vec::new();
        let mut late = Vec::new();
        for k in 0..600u64 {
            if let Some((_, text)) = changes.iter().find(|(at, _)| *at == k) {
                let at = s.reconfigure(&toml::from_str(text).unwrap()).unwrap();
                assert_eq!(at, k);
                late.push((
                    k + 3,
                    pb::SettingsChange {
                        k,
                        t: k as f64 * 1e-3,
                        text: text.to_string(),
                    },
                ));
            }
            let smp = sample(k);
            rec.push(Message::Sample(pb::Sample::of(&smp)));
            s.take(&wire::observation::<2>(&smp).unwrap(), 0);
            answer(&mut s, &mut rec, true);
            if publish {
                while let Some(i) = late.iter().position(|(when, _)| *when == k) {
                    rec.push(Message::SettingsChange(late.remove(i).1));
                }
            }
        }
        rec
    }

    #[test]
    fn settings_changes_are_installed_at_their_k_and_a_recording_without_them_says_so() {
        let changes = [
            (150, "scheme = \"tdc\""),
            (300, "gains.pole = 15.0"),
            (450, "scheme = \"mf\""),
        ];
        let rec = recorded_with_changes(&changes, true);
        let r = replay_with(&rec, "window_s = 0.05");
        assert!(r.ok(), "{}", r.text());
        assert_eq!((r.compared, r.settings_changes), (600, 3));
        // the independent check that the changes matter: the commands differ from k = 150 on
        // when they are not installed
        let mut plain = rec.clone();
        plain.retain(|m| !matches!(m, Message::SettingsChange(_)));
        let r = replay_with(&plain, "window_s = 0.05");
        assert!(!r.ok());
        assert_eq!(r.compared, 150, "{}", r.text());
        assert!(
            r.incomplete
                .as_deref()
                .unwrap()
                .contains("settings changed at k = 150"),
            "{}",
            r.text()
        );
        // one change of three lost: replayed up to it
        let mut two = rec.clone();
        two.retain(|m| !matches!(m, Message::SettingsChange(c) if c.k == 300));
        let r = replay_with(&two, "window_s = 0.05");
        assert_eq!(
            (r.compared, r.differ, r.settings_changes),
            (300, 0, 1),
            "{}",
            r.text()
        );
        assert!(
            r.incomplete.as_deref().unwrap().contains("k = 300"),
            "{}",
            r.text()
        );
        // a change the replay cannot install is reported, not skipped
        let mut bad = rec;
        for m in bad.iter_mut() {
            if let Message::SettingsChange(c) = m {
                if c.k == 300 {
                    c.text = "gains.pole = -1.0".into();
                }
            }
        }
        let r = replay_with(&bad, "window_s = 0.05");
        assert!(
            r.incomplete
                .as_deref()
                .unwrap()
                .contains("the settings change at k = 300"),
            "{}",
            r.text()
        );
    }

    #[test]
    fn a_command_written_before_its_sample_is_still_compared() {
        // The monitor drains the streams in turn, so a whole cycle can fall between its sample
        // drain and its command drain: the command is then in the file before its sample.
        let mut rec = recorded(&[1], None);
        let at = |rec: &[Message], f: &dyn Fn(&Message) -> bool| rec.iter().position(f).unwrap();
        let c = at(&rec, &|m| matches!(m, Message::Command(c) if c.k == 200));
        let cmd = rec.remove(c);
        let smp = at(&rec, &|m| matches!(m, Message::Sample(s) if s.k == 200));
        rec.insert(smp, cmd);
        let r = replay_with(&rec, "window_s = 0.05");
        assert!(r.ok(), "{}", r.text());
        assert_eq!(r.compared, 400);
    }

    #[test]
    fn a_recording_file_replays_through_the_streaming_reader_as_in_memory() {
        use crate::recording::Recorder;
        use crate::schema::Wire;
        let rec = recorded(&[1, 3, 2], None);
        let dir = std::env::temp_dir().join(format!("replay-file-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("r.mcap");
        let mut w = Recorder::create(&path, 0, None).unwrap();
        let mut s = session("window_s = 0.05");
        // re-create the wire messages: the sample exactly, the command from its recorded tau
        for m in &rec {
            match m {
                Message::Sample(x) => w.put(&Wire::Sample(x.to_wire())).unwrap(),
                Message::Command(x) => {
                    let mut c = Command {
                        k: x.k,
                        n: 2,
                        ..Command::default()
                    };
                    c.tau[..2].copy_from_slice(&x.tau);
                    w.put(&Wire::Command(c)).unwrap();
                }
                Message::Telemetry(t) => {
                    let tel = protocol::Telemetry {
                        k: t.k,
                        n: 2,
                        lost: t.lost,
                        after_gap: t.after_gap,
                        ..Default::default()
                    };
                    w.put(&Wire::Telemetry(tel)).unwrap();
                }
                _ => {}
            }
        }
        w.finish().unwrap();
        let back = crate::recording::Recording::open(&path).unwrap();
        assert_eq!(back.messages.len(), rec.len());
        let idx = Index::build(crate::recording::Reader::open(&path).unwrap()).unwrap();
        let r = drive(
            std::mem::replace(&mut s, session("window_s = 0.05")),
            &idx,
            crate::recording::Reader::open(&path).unwrap(),
        );
        assert!(r.ok(), "{}", r.text());
        assert_eq!(r.compared, 400);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
