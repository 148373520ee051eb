//! One observer for every run, live or in lockstep: each message goes through
//! [`Observer::message`] (counted per stream, recorded), each joined cycle through
//! [`Observer::joined`] (the event log, the rows: tracking, the plots' envelope, the last row,
//! `signals.csv`), and [`Observer::finish`] assembles the report, once. `monitor attach` and
//! `monitor run` feed it from the live join; `monitor sim` from the lockstep, through
//! [`Observe`]. Constant memory however long the run.

use crate::cycle::Cycle;
use crate::events::EventLog;
use crate::recording::param_change_of;
use crate::recording::tap::{Tap, TapReport};
use crate::report::{self, Summary};
use crate::schema::{pb, Wire};
use crate::signals::{CsvThread, SignalRow};
use crate::sink::RowSink;
use crate::timing::Timing;
use protocol::PERIOD_S;
use std::path::{Path, PathBuf};

/// What a driver that makes its cycles itself (the lockstep) hands them to: each cycle in k
/// order with its row, and each controller settings change as it is installed.
pub trait Observe {
    /// One cycle and its row.
    fn cycle(&mut self, c: &Cycle, row: &SignalRow);
    /// A controller settings change that holds from sample k: the TOML its timeline entry
    /// named, as the controller process publishes it.
    fn settings_change(&mut self, _k: u64, _toml: &str) {}
}

/// A closure sees the cycles only.
impl<F: FnMut(&Cycle, &SignalRow)> Observe for F {
    fn cycle(&mut self, c: &Cycle, row: &SignalRow) {
        self(c, row)
    }
}

/// Why a run's output could not be written.
#[derive(Debug, thiserror::Error)]
pub enum ObserverError {
    /// `what`: the operation and the file (`writing signals.csv`).
    #[error("{what}: {err}")]
    Io { what: String, err: std::io::Error },
    #[error("plots: {0}")]
    Plots(String),
    #[error("recording.mcap: {0}")]
    Recording(String),
}

fn io(what: impl Into<String>) -> impl FnOnce(std::io::Error) -> ObserverError {
    let what = what.into();
    move |err| ObserverError::Io { what, err }
}

/// Everything a run's messages and cycles go to.
pub struct Observer {
    /// Live: the cycles' latencies and the streams' sequence checks; in lockstep the sequence
    /// checks only (there is no clock).
    pub timing: Timing,
    pub events: EventLog,
    pub rows: RowSink,
    csv: CsvThread,
    /// The recorder thread (recording.mcap and the live view).
    tap: Option<Tap>,
    /// Parameter changes of the event log recorded so far.
    changes_recorded: usize,
    /// (k, TOML) of each controller settings change, as published.
    pub settings: Vec<(u64, String)>,
    pub first: Option<SignalRow>,
    out: PathBuf,
}

/// What a run adds to its report when it ends.
pub struct Finish<'a> {
    pub scenario: &'a str,
    pub setup: Vec<(String, String)>,
    /// Live: the plant's command budget, µs, and the wall time the histograms' logs start at.
    /// None in lockstep: the report has no timing metrics.
    pub timed: Option<(f64, std::time::SystemTime)>,
    pub failure: Option<String>,
    /// The timeline as the driver applied or sent it: (heading, one line per entry).
    pub timeline: Option<(String, Vec<String>)>,
    /// Write the PNG plots.
    pub plots: bool,
    /// The address the live view served (its setup line), when there was one.
    pub live_view: Option<String>,
}

/// What [`Observer::finish`] wrote.
pub struct Finished {
    pub summary: Summary,
    pub timing: Timing,
    /// The recorder thread's account (None without a recording or live view).
    pub tap: Option<TapReport>,
}

impl Observer {
    /// Writes into `out` (signals.csv in batches of `csv_batch` rows); judges tracking from
    /// `judge_after_s`; records through `tap` when given.
    pub fn new(
        out: &Path,
        judge_after_s: f64,
        csv_batch: usize,
        tap: Option<Tap>,
    ) -> Result<Self, ObserverError> {
        let path = out.join("signals.csv");
        let csv = CsvThread::start(&path, csv_batch)
            .map_err(io(format!("creating {}", path.display())))?;
        Ok(Self {
            timing: Timing::default(),
            events: EventLog::default(),
            rows: RowSink::new(judge_after_s),
            csv,
            tap,
            changes_recorded: 0,
            settings: Vec::new(),
            first: None,
            out: out.to_path_buf(),
        })
    }

    /// One message as the monitor received it: counted in its stream's sequence check (slots in
    /// the order of [`protocol::streams::CYCLE`]),
    /// a settings change kept for the report, and recorded.
    pub fn message(&mut self, w: Wire) {
        let seq = match &w {
            Wire::Sample(s) => Some((0, s.k)),
            Wire::Command(c) => Some((1, c.k)),
            Wire::Telemetry(t) => Some((2, t.k)),
            Wire::Truth(g) => Some((3, g.k)),
            Wire::SettingsChange(c) => {
                self.settings.push((c.k, c.text.clone()));
                None
            }
            _ => None,
        };
        if let Some((i, k)) = seq {
            self.timing.seq[i].see(k);
        }
        if let Some(t) = self.tap.as_mut() {
            t.send(w);
        }
    }

    /// One joined cycle, in k order, and its row: into the event log (a parameter change it
    /// registers is recorded), the rows and signals.csv.
    pub fn joined(&mut self, c: &Cycle, row: &SignalRow) {
        self.events.see(c, row.t);
        for ch in self.events.changes.iter().skip(self.changes_recorded) {
            if let Some(tap) = self.tap.as_mut() {
                tap.send(Wire::ParamChange(param_change_of(ch)));
            }
        }
        self.changes_recorded = self.events.changes.len();
        self.rows.push(row, &self.events);
        self.csv.push(*row);
        if self.first.is_none() {
            self.first = Some(*row);
        }
    }

    /// The run ended: the event log closed, the recording and signals.csv finished, the report
    /// assembled and written (`report.txt`, `summary.json`; live also the histograms), and the
    /// plots drawn.
    pub fn finish(mut self, f: Finish<'_>) -> Result<Finished, ObserverError> {
        self.events.close();
        let tap = self.tap.take().map(|t| {
            let tail = crate::recording::events_of(&self.events)
                .into_iter()
                .map(Wire::Event);
            t.finish(tail)
        });
        self.csv.finish().map_err(io("writing signals.csv"))?;
        let changes: Vec<(u64, f64, String)> = self
            .events
            .changes
            .iter()
            .map(|c| (c.k, c.t, c.describe()))
            .collect();
        let marks: Vec<f64> = changes.iter().map(|c| c.0 as f64 * PERIOD_S).collect();
        // Tracking is judged on the cycles with telemetry (the others have no q_ref).
        let tracking = (self.rows.judged > 0).then(|| self.rows.acc.finish());
        let mut setup = f.setup;
        if let Some(t) = &tap {
            setup.extend(tap_lines(
                t,
                &self.out.join("recording.mcap"),
                f.live_view.as_deref(),
            ));
        }
        let mut s = report::summarize(f.scenario, setup, &self.timing, changes, tracking);
        s.cycles = self.rows.rows;
        s.duration_s = self.rows.rows as f64 * PERIOD_S;
        match f.timed {
            Some((budget_us, _)) => s.budget_us = budget_us,
            None => s.metrics.clear(),
        }
        s.controller_changes =
            crate::timeline::controller_changes(&self.events.controller_changes, &self.settings);
        s.events = Some(self.events);
        s.failure = f.failure;
        s.timeline = f.timeline;
        let out = &self.out;
        std::fs::write(out.join("report.txt"), report::report_txt(&s))
            .map_err(io("writing report.txt"))?;
        let json =
            serde_json::to_string_pretty(&s).map_err(|e| io("writing summary.json")(e.into()))?;
        std::fs::write(out.join("summary.json"), json).map_err(io("writing summary.json"))?;
        if let Some((_, start)) = f.timed {
            report::write_histograms(out, &self.timing, start)
                .map_err(io("writing the histograms"))?;
        }
        if f.plots {
            crate::plots::signal_plots(out, f.scenario, &self.rows.env.rows(), &marks)
                .map_err(ObserverError::Plots)?;
            if f.timed.is_some() {
                crate::plots::timing_plots(out, f.scenario, &self.timing, &marks)
                    .map_err(ObserverError::Plots)?;
            }
        }
        Ok(Finished {
            summary: s,
            timing: self.timing,
            tap,
        })
    }
}

/// The setup lines saying how the recording and the live view went.
fn tap_lines(t: &TapReport, rec_path: &Path, live_view: Option<&str>) -> Vec<(String, String)> {
    let mut setup = Vec::new();
    let dropped = if t.dropped > 0 {
        format!(", {} NOT recorded (the writer fell behind)", t.dropped)
    } else {
        String::new()
    };
    match (&t.failed, t.recorded) {
        (Some(e), _) => setup.push(("recording".into(), format!("FAILED, incomplete: {e}"))),
        (None, Some(n)) => {
            let mb = std::fs::metadata(rec_path).map(|m| m.len()).unwrap_or(0) as f64 / 1e6;
            setup.push((
                "recording".into(),
                format!("recording.mcap: {n} messages, {mb:.1} MB{dropped}"),
            ));
        }
        (None, None) => {}
    }
    if let Some(addr) = live_view {
        setup.push((
            "live view".into(),
            format!(
                "Foxglove WebSocket on {addr}: {} messages logged, {} client(s) at the end{}",
                t.served,
                t.clients,
                if t.recorded.is_none() {
                    dropped
                } else {
                    String::new()
                }
            ),
        ));
    }
    setup
}

/// The four messages of a cycle the lockstep made, in the order a live monitor drains them.
pub fn messages_of(c: &Cycle) -> impl Iterator<Item = Wire> {
    [
        c.sample.map(Wire::Sample),
        c.command.map(Wire::Command),
        c.telemetry.map(Wire::Telemetry),
        Some(Wire::Truth(c.truth)),
    ]
    .into_iter()
    .flatten()
}

/// The lockstep hands its cycles to the observer as a live monitor receives them: each
/// message, then the joined cycle.
impl Observe for Observer {
    fn cycle(&mut self, c: &Cycle, row: &SignalRow) {
        if self.tap.is_some() {
            for w in messages_of(c) {
                self.message(w);
            }
        } else {
            // what message() counts, without copying the messages into Wire values for no one
            let ks = [
                c.sample.map(|x| x.k),
                c.command.map(|x| x.k),
                c.telemetry.map(|x| x.k),
                Some(c.truth.k),
            ];
            for (i, k) in ks.into_iter().enumerate() {
                if let Some(k) = k {
                    self.timing.seq[i].see(k);
                }
            }
        }
        self.timing.add_untimed(&c.truth, c.command.is_some());
        self.joined(c, row);
    }

    fn settings_change(&mut self, k: u64, toml: &str) {
        self.message(Wire::SettingsChange(pb::SettingsChange {
            k,
            t: k as f64 * PERIOD_S,
            text: toml.to_string(),
        }));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recording::tap::Pace;
    use crate::recording::{Recorder, Recording};
    use protocol::{Sample, Truth};

    fn cycle(k: u64, epoch: u64) -> Cycle {
        Cycle {
            truth: Truth {
                k,
                t_k_ns: k * 1_000_000,
                epoch,
                n: 2,
                ..Truth::default()
            },
            sample: Some(Sample {
                k,
                n: 2,
                ..Sample::default()
            }),
            command: None,
            telemetry: None,
            lost_before: 0,
            restart: false,
        }
    }

    #[test]
    fn what_a_lockstep_hands_over_is_counted_recorded_and_reported_once() {
        let dir = std::env::temp_dir().join(format!("observer-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let rec = Recorder::create(&dir.join("recording.mcap"), 0, None).unwrap();
        let tap = Tap::start(Some(rec), None, 0, Pace::Wait).unwrap();
        let mut o = Observer::new(&dir, 0.0, 4, Some(tap)).unwrap();
        // 10 cycles, a parameter change at k = 6, a settings change from k = 3
        for k in 0..10 {
            if k == 3 {
                o.settings_change(3, "scheme = \"pid\"\n");
            }
            let c = cycle(k, u64::from(k >= 6));
            let row = crate::signals::row_of(&c, k as f64 * PERIOD_S);
            o.cycle(&c, &row);
        }
        let done = o
            .finish(Finish {
                scenario: "unit",
                setup: Vec::new(),
                timed: None,
                failure: None,
                timeline: Some(("timeline as applied".into(), vec!["entry".into()])),
                plots: false,
                live_view: None,
            })
            .unwrap();
        let s = &done.summary;
        assert_eq!((s.cycles, s.metrics.len()), (10, 0));
        assert_eq!(s.sequence[0].1.received, 10);
        assert_eq!(s.sequence[3].1.received, 10);
        assert_eq!(s.parameter_changes.len(), 1);
        assert_eq!(s.parameter_changes[0].0, 6);
        let tap = done.tap.unwrap();
        assert_eq!((tap.failed, tap.dropped), (None, 0));
        let r = Recording::open(&dir.join("recording.mcap")).unwrap();
        assert_eq!(r.samples.len(), 10);
        assert_eq!(r.truth.len(), 10);
        assert_eq!(r.param_changes.len(), 1);
        assert_eq!(r.settings_changes.len(), 1);
        assert_eq!(r.settings_changes[0].k, 3);
        let txt = std::fs::read_to_string(dir.join("report.txt")).unwrap();
        assert!(txt.ends_with("\ntimeline as applied\n  entry\n"), "{txt}");
        assert!(txt.contains("recording.mcap: "), "{txt}");
        let csv = std::fs::read_to_string(dir.join("signals.csv")).unwrap();
        assert_eq!(csv.lines().count(), 11);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
