//! `recording.mcap`: every message that went over the wire, as the monitor received it, in a
//! standard container that Foxglove, PlotJuggler and the `mcap` tools open directly.
//!
//! One channel per stream (`/ramp/samples`, `/ramp/commands`, `/ramp/telemetry`, `/ramp/truth`)
//! plus `/ramp/param_changes` and `/ramp/events`. Messages are JSON with a JSON Schema (encoding
//! `json`, schema encoding `jsonschema`, which Foxglove reads natively); field names are the
//! protocol's, arrays carry only the n joints in use, matrices are n×n row-major. A non-finite
//! number is written as `null` (JSON has no NaN). Each message is logged at its cycle's t_k
//! (log time) and stamped with its sender's publish time, both mapped from CLOCK_MONOTONIC to the
//! wall clock of the run's start so the tools show real dates. Chunks are zstd-compressed.
//!
//! The scenario the run used is stored in a metadata record (`ramp.scenario`: its path and text),
//! so `monitor replay` can rebuild the controller without anything else.
//!
//! Writing is streaming (the writer keeps one chunk in memory), so an hour-long run costs no
//! memory; reading ([`Recording::open`]) maps the file.

use protocol::{Command, Sample, Telemetry, Truth, MAX_JOINTS};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

/// The stream topics, in channel order.
pub const TOPICS: [&str; 6] = [
    "/ramp/samples",
    "/ramp/commands",
    "/ramp/telemetry",
    "/ramp/truth",
    "/ramp/param_changes",
    "/ramp/events",
];

/// Name of the metadata record holding the scenario.
pub const SCENARIO_METADATA: &str = "ramp.scenario";

fn opt(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}
fn opts(v: &[f64]) -> Vec<Option<f64>> {
    v.iter().map(|x| opt(*x)).collect()
}
fn mat(m: &[f64], n: usize) -> Vec<Option<f64>> {
    (0..n * n)
        .map(|i| opt(m[(i / n) * MAX_JOINTS + i % n]))
        .collect()
}
fn joints(n: u32) -> usize {
    (n as usize).min(MAX_JOINTS)
}

/// `ramp::Sample/v1` as recorded.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct SampleRec {
    pub k: u64,
    pub t_k_ns: u64,
    pub publish_ns: u64,
    pub n: u32,
    pub flags: u32,
    pub q: Vec<Option<f64>>,
    pub qd: Vec<Option<f64>>,
    pub tau: Vec<Option<f64>>,
}

impl SampleRec {
    pub fn of(s: &Sample) -> Self {
        let n = joints(s.n);
        Self {
            k: s.k,
            t_k_ns: s.t_k_ns,
            publish_ns: s.publish_ns,
            n: s.n,
            flags: s.flags,
            q: opts(&s.q[..n]),
            qd: opts(&s.qd[..n]),
            tau: opts(&s.tau[..n]),
        }
    }

    /// Back to the wire type (`null` becomes NaN: the controller treats every non-finite value
    /// alike).
    pub fn to_sample(&self) -> Sample {
        let mut s = Sample {
            k: self.k,
            t_k_ns: self.t_k_ns,
            publish_ns: self.publish_ns,
            n: self.n,
            flags: self.flags,
            ..Sample::default()
        };
        for (dst, src) in [
            (&mut s.q, &self.q),
            (&mut s.qd, &self.qd),
            (&mut s.tau, &self.tau),
        ] {
            for (d, v) in dst.iter_mut().zip(src) {
                *d = v.unwrap_or(f64::NAN);
            }
        }
        s
    }
}

/// `ramp::Command/v1` as recorded.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct CommandRec {
    pub k: u64,
    pub recv_ns: u64,
    pub compute_ns: u64,
    pub send_ns: u64,
    pub n: u32,
    pub flags: u32,
    pub tau: Vec<Option<f64>>,
}

impl CommandRec {
    pub fn of(c: &Command) -> Self {
        Self {
            k: c.k,
            recv_ns: c.recv_ns,
            compute_ns: c.compute_ns,
            send_ns: c.send_ns,
            n: c.n,
            flags: c.flags,
            tau: opts(&c.tau[..joints(c.n)]),
        }
    }
}

/// `ramp::Telemetry/v2` as recorded (`m_bar` n×n row-major).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct TelemetryRec {
    pub k: u64,
    pub t_k_ns: u64,
    pub recv_ns: u64,
    pub interarrival_ns: u64,
    pub estimate_ns: u64,
    pub cycle_ns: u64,
    pub n: u32,
    pub flags: u32,
    pub lost: u32,
    /// v2: samples received since the last gap, this one included (absent in older recordings).
    #[serde(default)]
    pub after_gap: u32,
    pub q_ref: Vec<Option<f64>>,
    pub qd_ref: Vec<Option<f64>>,
    pub qdd_ref: Vec<Option<f64>>,
    pub e: Vec<Option<f64>>,
    pub tau: Vec<Option<f64>>,
    pub m_bar: Vec<Option<f64>>,
    pub n_bar: Vec<Option<f64>>,
    pub cond: Option<f64>,
    pub residual: Option<f64>,
}

impl TelemetryRec {
    pub fn of(t: &Telemetry) -> Self {
        let n = joints(t.n);
        Self {
            k: t.k,
            t_k_ns: t.t_k_ns,
            recv_ns: t.recv_ns,
            interarrival_ns: t.interarrival_ns,
            estimate_ns: t.estimate_ns,
            cycle_ns: t.cycle_ns,
            n: t.n,
            flags: t.flags,
            lost: t.lost,
            after_gap: t.after_gap,
            q_ref: opts(&t.q_ref[..n]),
            qd_ref: opts(&t.qd_ref[..n]),
            qdd_ref: opts(&t.qdd_ref[..n]),
            e: opts(&t.e[..n]),
            tau: opts(&t.tau[..n]),
            m_bar: mat(&t.m_bar, n),
            n_bar: opts(&t.n_bar[..n]),
            cond: opt(t.cond),
            residual: opt(t.residual),
        }
    }
}

/// `ramp::Truth/v1` as recorded (`m` n×n row-major).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct TruthRec {
    pub k: u64,
    pub t_k_ns: u64,
    pub wake_ns: u64,
    pub publish_ns: u64,
    pub cmd_arrival_ns: u64,
    pub applied_ns: u64,
    pub epoch: u64,
    pub misses: u64,
    pub n: u32,
    pub flags: u32,
    pub q: Vec<Option<f64>>,
    pub qd: Vec<Option<f64>>,
    pub tau: Vec<Option<f64>>,
    pub m: Vec<Option<f64>>,
    pub n_vec: Vec<Option<f64>>,
}

impl TruthRec {
    pub fn of(g: &Truth) -> Self {
        let n = joints(g.n);
        Self {
            k: g.k,
            t_k_ns: g.t_k_ns,
            wake_ns: g.wake_ns,
            publish_ns: g.publish_ns,
            cmd_arrival_ns: g.cmd_arrival_ns,
            applied_ns: g.applied_ns,
            epoch: g.epoch,
            misses: g.misses,
            n: g.n,
            flags: g.flags,
            q: opts(&g.q[..n]),
            qd: opts(&g.qd[..n]),
            tau: opts(&g.tau[..n]),
            m: mat(&g.m, n),
            n_vec: opts(&g.n_vec[..n]),
        }
    }
}

/// A parameter change as the plant acknowledged it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ParamChangeRec {
    pub k: u64,
    pub t: f64,
    pub from_epoch: u64,
    pub to_epoch: u64,
}

/// An event of the run (misses, safe torque, a silent or dead peer, a restart).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct EventRec {
    pub k: u64,
    pub t: f64,
    pub kind: String,
    pub text: String,
}

/// Why a recording cannot be written or read.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    #[error("{0}: {1}")]
    Io(String, std::io::Error),
    #[error("mcap: {0}")]
    Mcap(#[from] mcap::McapError),
    #[error("{what}: {why}")]
    Format { what: String, why: String },
}

/// The streaming writer.
pub struct Recorder {
    w: mcap::Writer<BufWriter<File>>,
    ch: [u16; 6],
    seq: [u32; 6],
    /// wall − monotonic at the start, ns.
    offset_ns: i128,
    /// Sender time of cycle k = 0 (so a command, which has no t_k, is logged at its cycle's).
    t0_ns: Option<u64>,
    pub messages: u64,
}

fn schema<T: JsonSchema>() -> Vec<u8> {
    serde_json::to_vec(&schemars::schema_for!(T)).unwrap_or_default()
}

impl Recorder {
    /// Creates `path`; `offset_ns` maps CLOCK_MONOTONIC to the wall clock (wall − monotonic),
    /// `scenario` is the scenario's (path, text) when known.
    pub fn create(
        path: &Path,
        offset_ns: i128,
        scenario: Option<(&str, &str)>,
    ) -> Result<Self, RecordingError> {
        let file =
            File::create(path).map_err(|e| RecordingError::Io(path.display().to_string(), e))?;
        let mut w = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            // Level 3 keeps up with 4000 messages/s on one core (level 15 fell more than the
            // subscribers' one second behind: the run lost cycles); level 9 saves only 7 %.
            .compression_level(3)
            .chunk_size(Some(4 << 20))
            .profile("")
            .library("ramp monitor")
            .create(BufWriter::with_capacity(1 << 20, file))?;
        let schemas = [
            ("ramp.Sample", schema::<SampleRec>()),
            ("ramp.Command", schema::<CommandRec>()),
            ("ramp.Telemetry", schema::<TelemetryRec>()),
            ("ramp.Truth", schema::<TruthRec>()),
            ("ramp.ParamChange", schema::<ParamChangeRec>()),
            ("ramp.Event", schema::<EventRec>()),
        ];
        let mut ch = [0u16; 6];
        for (i, (name, data)) in schemas.iter().enumerate() {
            let sid = w.add_schema(name, "jsonschema", data)?;
            ch[i] = w.add_channel(sid, TOPICS[i], "json", &BTreeMap::new())?;
        }
        if let Some((p, text)) = scenario {
            let mut m = BTreeMap::new();
            m.insert("path".to_string(), p.to_string());
            m.insert("text".to_string(), text.to_string());
            w.write_metadata(&mcap::records::Metadata {
                name: SCENARIO_METADATA.into(),
                metadata: m,
            })?;
        }
        Ok(Self {
            w,
            ch,
            seq: [0; 6],
            offset_ns,
            t0_ns: None,
            messages: 0,
        })
    }

    fn wall(&self, mono_ns: u64) -> u64 {
        (mono_ns as i128 + self.offset_ns).clamp(0, u64::MAX as i128) as u64
    }

    fn log_of_k(&self, k: u64, fallback_ns: u64) -> u64 {
        match self.t0_ns {
            Some(t0) => self.wall(t0.saturating_add(k.saturating_mul(protocol::PERIOD_NS))),
            None => self.wall(fallback_ns),
        }
    }

    fn put<T: Serialize>(
        &mut self,
        i: usize,
        log_ns: u64,
        pub_ns: u64,
        msg: &T,
    ) -> Result<(), RecordingError> {
        let data = serde_json::to_vec(msg).map_err(|e| RecordingError::Format {
            what: TOPICS[i].into(),
            why: e.to_string(),
        })?;
        self.seq[i] = self.seq[i].wrapping_add(1);
        self.w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: self.ch[i],
                sequence: self.seq[i],
                log_time: log_ns,
                publish_time: pub_ns,
            },
            &data,
        )?;
        self.messages += 1;
        Ok(())
    }

    pub fn sample(&mut self, s: &Sample) -> Result<(), RecordingError> {
        if self.t0_ns.is_none() || s.k == 0 {
            self.t0_ns = Some(
                s.t_k_ns
                    .saturating_sub(s.k.saturating_mul(protocol::PERIOD_NS)),
            );
        }
        let (log, p) = (self.wall(s.t_k_ns), self.wall(s.publish_ns));
        self.put(0, log, p, &SampleRec::of(s))
    }

    pub fn command(&mut self, c: &Command) -> Result<(), RecordingError> {
        let (log, p) = (self.log_of_k(c.k, c.send_ns), self.wall(c.send_ns));
        self.put(1, log, p, &CommandRec::of(c))
    }

    pub fn telemetry(&mut self, t: &Telemetry) -> Result<(), RecordingError> {
        let (log, p) = (self.wall(t.t_k_ns), self.wall(t.recv_ns + t.cycle_ns));
        self.put(2, log, p, &TelemetryRec::of(t))
    }

    pub fn truth(&mut self, g: &Truth) -> Result<(), RecordingError> {
        let (log, p) = (self.wall(g.t_k_ns), self.wall(g.applied_ns));
        self.put(3, log, p, &TruthRec::of(g))
    }

    pub fn param_change(&mut self, c: &ParamChangeRec) -> Result<(), RecordingError> {
        let log = self.log_of_k(c.k, 0);
        self.put(4, log, log, c)
    }

    pub fn event(&mut self, e: &EventRec) -> Result<(), RecordingError> {
        let log = self.log_of_k(e.k, 0);
        self.put(5, log, log, e)
    }

    /// The run's parameter changes and its events (safe-torque and controller-silent periods,
    /// plant restarts, deaths) at their cycles' times, then [`Recorder::finish`].
    pub fn finish_with(mut self, ev: &crate::events::EventLog) -> Result<u64, RecordingError> {
        for c in &ev.changes {
            self.param_change(&ParamChangeRec {
                k: c.k,
                t: c.t,
                from_epoch: c.from_epoch,
                to_epoch: c.to_epoch,
            })?;
        }
        let t = |k: u64| k as f64 * protocol::PERIOD_S;
        let mut list: Vec<EventRec> = Vec::new();
        for (kind, periods) in [
            ("safe_torque", &ev.safe_torque),
            ("controller_silent", &ev.controller_silent),
        ] {
            for p in periods {
                list.push(EventRec {
                    k: p.start_k,
                    t: t(p.start_k),
                    kind: kind.into(),
                    text: format!("k = {} .. {} ({} cycles)", p.start_k, p.end_k, p.cycles),
                });
            }
        }
        for k in &ev.restarts {
            list.push(EventRec {
                k: *k,
                t: t(*k),
                kind: "plant_restart".into(),
                text: String::new(),
            });
        }
        for d in &ev.deaths {
            list.push(EventRec {
                k: d.k,
                t: t(d.k),
                kind: format!("{}_gone", d.who),
                text: d.how.clone(),
            });
        }
        list.sort_by_key(|e| e.k);
        for e in &list {
            self.event(e)?;
        }
        self.finish()
    }

    /// Writes the summary and closes the file.
    pub fn finish(mut self) -> Result<u64, RecordingError> {
        self.w.finish()?;
        Ok(self.messages)
    }
}

/// A recording read back.
#[derive(Debug, Clone, Default)]
pub struct Recording {
    /// (path, text) of the scenario, if stored.
    pub scenario: Option<(String, String)>,
    pub samples: Vec<SampleRec>,
    pub commands: Vec<CommandRec>,
    pub telemetry: Vec<TelemetryRec>,
    /// Truth messages (only counted and checked for order: replay does not need their content).
    pub truth_ks: Vec<u64>,
    pub param_changes: Vec<ParamChangeRec>,
    pub events: Vec<EventRec>,
    /// Channel topic → (schema name, schema encoding, message encoding).
    pub channels: BTreeMap<String, (String, String, String)>,
}

impl Recording {
    /// Reads `path` (memory-mapped).
    pub fn open(path: &Path) -> Result<Self, RecordingError> {
        let what = path.display().to_string();
        let file = File::open(path).map_err(|e| RecordingError::Io(what.clone(), e))?;
        // SAFETY: the file is only read; a concurrent writer could change it under the map,
        // which the reader's CRC and bounds checks turn into an error, not undefined output.
        let map = unsafe { memmap2::Mmap::map(&file) }
            .map_err(|e| RecordingError::Io(what.clone(), e))?;
        Self::parse(&map)
    }

    /// Parses an MCAP file's bytes.
    pub fn parse(buf: &[u8]) -> Result<Self, RecordingError> {
        let mut r = Recording::default();
        if let Some(summary) = mcap::Summary::read(buf)? {
            for idx in &summary.metadata_indexes {
                let m = mcap::read::metadata(buf, idx)?;
                if m.name == SCENARIO_METADATA {
                    if let (Some(p), Some(t)) = (m.metadata.get("path"), m.metadata.get("text")) {
                        r.scenario = Some((p.clone(), t.clone()));
                    }
                }
            }
        }
        fn de<T: for<'a> Deserialize<'a>>(topic: &str, data: &[u8]) -> Result<T, RecordingError> {
            serde_json::from_slice(data).map_err(|e| RecordingError::Format {
                what: topic.into(),
                why: e.to_string(),
            })
        }
        for m in mcap::MessageStream::new(buf)? {
            let m = m?;
            let topic = m.channel.topic.as_str();
            r.channels.entry(topic.to_string()).or_insert_with(|| {
                let (name, enc) = m
                    .channel
                    .schema
                    .as_ref()
                    .map(|s| (s.name.clone(), s.encoding.clone()))
                    .unwrap_or_default();
                (name, enc, m.channel.message_encoding.clone())
            });
            match topic {
                "/ramp/samples" => r.samples.push(de(topic, &m.data)?),
                "/ramp/commands" => r.commands.push(de(topic, &m.data)?),
                "/ramp/telemetry" => r.telemetry.push(de(topic, &m.data)?),
                "/ramp/truth" => {
                    let t: TruthRec = de(topic, &m.data)?;
                    r.truth_ks.push(t.k);
                }
                "/ramp/param_changes" => r.param_changes.push(de(topic, &m.data)?),
                "/ramp/events" => r.events.push(de(topic, &m.data)?),
                _ => {}
            }
        }
        Ok(r)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_stream_round_trips_with_only_the_joints_in_use_and_nan_as_null() {
        let dir = std::env::temp_dir().join(format!("rec-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("r.mcap");
        let mut rec =
            Recorder::create(&path, 1_000_000_000, Some(("s.toml", "name = \"x\"\n"))).unwrap();
        for k in 0..100u64 {
            let mut s = Sample {
                k,
                t_k_ns: 5_000_000 + k * 1_000_000,
                publish_ns: 5_000_100 + k * 1_000_000,
                n: 3,
                ..Sample::default()
            };
            s.q[..3].copy_from_slice(&[0.1 * k as f64, -1.0 / 3.0, f64::NAN]);
            s.q[3] = 99.0; // padding: must not be recorded
            rec.sample(&s).unwrap();
            let mut c = Command {
                k,
                n: 3,
                send_ns: s.publish_ns + 50_000,
                ..Command::default()
            };
            c.tau[..3].copy_from_slice(&[1.0, 2.0 / 7.0, -3e-300]);
            rec.command(&c).unwrap();
            let mut t = Telemetry {
                k,
                n: 3,
                t_k_ns: s.t_k_ns,
                cond: f64::INFINITY,
                ..Telemetry::default()
            };
            t.m_bar[MAX_JOINTS + 2] = 4.5; // M̄23
            rec.telemetry(&t).unwrap();
            rec.truth(&Truth {
                k,
                n: 3,
                t_k_ns: s.t_k_ns,
                ..Truth::default()
            })
            .unwrap();
        }
        rec.param_change(&ParamChangeRec {
            k: 50,
            t: 0.05,
            from_epoch: 0,
            to_epoch: 1,
        })
        .unwrap();
        rec.event(&EventRec {
            k: 7,
            t: 0.007,
            kind: "miss".into(),
            text: "x".into(),
        })
        .unwrap();
        assert_eq!(rec.finish().unwrap(), 402);
        let r = Recording::open(&path).unwrap();
        assert_eq!(r.scenario, Some(("s.toml".into(), "name = \"x\"\n".into())));
        assert_eq!(
            (
                r.samples.len(),
                r.commands.len(),
                r.telemetry.len(),
                r.truth_ks.len()
            ),
            (100, 100, 100, 100)
        );
        assert_eq!(r.samples[10].q, vec![Some(1.0), Some(-1.0 / 3.0), None]);
        // bit-exact floats (the shortest round-trip decimal)
        assert_eq!(
            r.commands[3].tau,
            vec![Some(1.0), Some(2.0 / 7.0), Some(-3e-300)]
        );
        assert_eq!(r.telemetry[0].m_bar.len(), 9);
        assert_eq!(
            (r.telemetry[0].m_bar[5], r.telemetry[0].cond),
            (Some(4.5), None)
        );
        assert!(r.samples.iter().map(|s| s.k).eq(0..100));
        let back = r.samples[10].to_sample();
        assert!(back.q[2].is_nan() && back.q[1] == -1.0 / 3.0 && back.n == 3);
        assert_eq!(r.param_changes.len(), 1);
        assert_eq!(r.events[0].kind, "miss");
        for t in &TOPICS {
            let (schema, enc, msg) = &r.channels[*t];
            assert!(schema.starts_with("ramp."), "{t}");
            assert_eq!((enc.as_str(), msg.as_str()), ("jsonschema", "json"));
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
