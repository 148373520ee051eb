//! `recording.mcap`: every message that went over the wire, as the monitor received it, in a
//! standard container that Foxglove, PlotJuggler, the `mcap` CLI and Python's `mcap` read.
//!
//! One channel per stream (`/ramp/samples`, `/ramp/commands`, `/ramp/telemetry`, `/ramp/truth`)
//! plus `/ramp/param_changes`, `/ramp/events` and `/ramp/settings_changes` (what replay installs); the messages are protobuf ([`crate::schema`],
//! `proto/ramp.proto`), each channel's schema the `FileDescriptorSet` of that file. What replay
//! needs is exact; telemetry and truth are `float` (see the `.proto`).
//!
//! Sized for hours: chunks of 4 MiB, zstd level [`ZSTD_LEVEL`], and no per-message index (it cost
//! 0.23 GB an hour and no reader we use needs it: the chunk index, which is written, serves
//! Foxglove, PlotJuggler and `mcap` seeking by time; [`Reader`] and Python's `mcap` read
//! linearly). The scenario the run used is a metadata record (`ramp.scenario`: its path and
//! text), so `monitor replay` can rebuild the controller from the recording alone.
//!
//! Writing streams (one chunk in memory); so does reading ([`Reader`]: one chunk at a time,
//! from a `Read`), so an hour-long recording costs no more memory than a second of it.
//! Recordings of the JSON format of earlier versions are refused with a message that says so.

pub mod tap;

pub use crate::schema::TOPICS;
use crate::schema::{self, pb, Encoded, Encoder, Wire, ENCODING, SCHEMAS};
use mcap::records::Record;
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader};
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufWriter, Read};
use std::path::Path;

/// Name of the metadata record holding the scenario.
pub const SCENARIO_METADATA: &str = "ramp.scenario";

/// zstd level of the chunks. On these protobuf streams levels 6–15 save 1 % over 3; 17 and 19
/// save 10–12 % but compress at 2–3 MB/s, about what the 7-joint streams produce (BENCHMARKS.md
/// "Recording size").
pub const ZSTD_LEVEL: u32 = 3;

/// Threads zstd compresses a chunk with. 0: on the recorder's own thread, which is already off
/// the join (the monitor's loop hands messages over and never waits for the writer); a worker
/// thread of zstd's would only add a third busy thread on a two-core machine.
pub const COMPRESSION_THREADS: u32 = 0;

/// Why a recording cannot be written or read.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    #[error("{0}: {1}")]
    Io(String, std::io::Error),
    #[error("not a readable MCAP file: {0}")]
    Mcap(#[from] mcap::McapError),
    #[error("{what}: {why}")]
    Format { what: String, why: String },
    #[error(
        "{0}: a recording of an earlier version (JSON messages); this version reads protobuf \
         recordings only: replay it with the version that wrote it"
    )]
    OldFormat(String),
}

/// The streaming writer.
pub struct Recorder {
    w: mcap::Writer<BufWriter<File>>,
    ch: [u16; TOPICS.len()],
    seq: [u32; TOPICS.len()],
    enc: Encoder,
    pub messages: u64,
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
            .compression_level(ZSTD_LEVEL)
            .compression_threads(COMPRESSION_THREADS)
            .chunk_size(Some(4 << 20))
            .emit_message_indexes(false)
            .profile("")
            .library("ramp monitor")
            .create(BufWriter::with_capacity(1 << 20, file))?;
        let mut ch = [0u16; TOPICS.len()];
        for i in 0..TOPICS.len() {
            let sid = w.add_schema(SCHEMAS[i], ENCODING, schema::FILE_DESCRIPTOR_SET)?;
            ch[i] = w.add_channel(sid, TOPICS[i], ENCODING, &BTreeMap::new())?;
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
            seq: [0; TOPICS.len()],
            enc: Encoder::new(offset_ns),
            messages: 0,
        })
    }

    /// Writes one message encoded elsewhere (the recorder thread encodes once for the
    /// recording and the live view).
    pub fn write(&mut self, e: &Encoded<'_>) -> Result<(), RecordingError> {
        let i = e.topic;
        self.seq[i] = self.seq[i].wrapping_add(1);
        self.w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: self.ch[i],
                sequence: self.seq[i],
                log_time: e.log_ns,
                publish_time: e.publish_ns,
            },
            e.data,
        )?;
        self.messages += 1;
        Ok(())
    }

    /// Encodes and writes one message with the recorder's own encoder.
    pub fn put(&mut self, w: &Wire) -> Result<(), RecordingError> {
        let mut enc = std::mem::take(&mut self.enc);
        let r = {
            let e = enc.encode(w);
            self.write(&e)
        };
        self.enc = enc;
        r
    }

    /// Writes the summary (chunk, schema, channel, metadata indexes and statistics) and closes
    /// the file.
    pub fn finish(mut self) -> Result<u64, RecordingError> {
        self.w.finish()?;
        Ok(self.messages)
    }
}

/// The events of a run (safe-torque and controller-silent periods, plant restarts, deaths) as
/// messages, in k order. (Parameter changes are sent as they are seen.)
pub fn events_of(ev: &crate::events::EventLog) -> Vec<pb::Event> {
    let t = |k: u64| k as f64 * protocol::PERIOD_S;
    let mut list: Vec<pb::Event> = Vec::new();
    for (kind, periods) in [
        ("safe_torque", &ev.safe_torque),
        ("controller_silent", &ev.controller_silent),
    ] {
        for p in periods {
            list.push(pb::Event {
                k: p.start_k,
                t: t(p.start_k),
                kind: kind.into(),
                text: format!("k = {} .. {} ({} cycles)", p.start_k, p.end_k, p.cycles),
            });
        }
    }
    for k in &ev.restarts {
        list.push(pb::Event {
            k: *k,
            t: t(*k),
            kind: "plant_restart".into(),
            text: String::new(),
        });
    }
    for d in &ev.deaths {
        list.push(pb::Event {
            k: d.k,
            t: t(d.k),
            kind: format!("{}_gone", d.who),
            text: d.how.clone(),
        });
    }
    list.sort_by_key(|e| e.k);
    list
}

/// The parameter change of the event log as a message.
pub fn param_change_of(c: &crate::events::Change) -> pb::ParamChange {
    pb::ParamChange {
        k: c.k,
        t: c.t,
        from_epoch: c.from_epoch,
        to_epoch: c.to_epoch,
    }
}

/// One recorded message, decoded.
#[derive(Debug, Clone, PartialEq)]
pub enum Message {
    Sample(pb::Sample),
    Command(pb::Command),
    Telemetry(pb::Telemetry),
    Truth(pb::Truth),
    ParamChange(pb::ParamChange),
    Event(pb::Event),
    SettingsChange(pb::SettingsChange),
}

/// Reads a recording record by record from any `Read`, one decompressed chunk in memory at a
/// time; an iterator of its messages in file order (the order the monitor received them).
pub struct Reader<R: Read> {
    src: R,
    what: String,
    lr: LinearReader,
    schemas: HashMap<u16, (String, String)>,
    /// channel id → topic index, for the channels of ours.
    channels: HashMap<u16, usize>,
    /// The scenario, once its metadata record has been read (it precedes every message).
    pub scenario: Option<(String, String)>,
    /// Topic → (schema name, schema encoding, message encoding), as read so far.
    pub topics: BTreeMap<String, (String, String, String)>,
    done: bool,
}

impl Reader<std::io::BufReader<File>> {
    /// Opens `path` for reading.
    pub fn open(path: &Path) -> Result<Self, RecordingError> {
        let what = path.display().to_string();
        let f = File::open(path).map_err(|e| RecordingError::Io(what.clone(), e))?;
        Ok(Self::new(
            std::io::BufReader::with_capacity(1 << 16, f),
            &what,
        ))
    }
}

fn decode<M: prost::Message + Default>(
    what: &str,
    i: usize,
    data: &[u8],
) -> Result<M, RecordingError> {
    M::decode(data).map_err(|e| RecordingError::Format {
        what: format!("{what} ({})", TOPICS[i]),
        why: e.to_string(),
    })
}

impl<R: Read> Reader<R> {
    /// Reads from `src`; `what` names it in errors.
    pub fn new(src: R, what: &str) -> Self {
        Self {
            src,
            what: what.to_string(),
            lr: LinearReader::new(),
            schemas: HashMap::new(),
            channels: HashMap::new(),
            scenario: None,
            topics: BTreeMap::new(),
            done: false,
        }
    }

    fn next_message(&mut self) -> Result<Option<Message>, RecordingError> {
        loop {
            let Some(ev) = self.lr.next_event() else {
                return Ok(None);
            };
            let (opcode, data) = match ev? {
                LinearReadEvent::ReadRequest(need) => {
                    let n = self
                        .src
                        .read(self.lr.insert(need))
                        .map_err(|e| RecordingError::Io(self.what.clone(), e))?;
                    self.lr.notify_read(n);
                    continue;
                }
                LinearReadEvent::Record { data, opcode } => (opcode, data),
            };
            match mcap::parse_record(opcode, data)? {
                Record::Schema { header, .. } => {
                    self.schemas
                        .insert(header.id, (header.name, header.encoding));
                }
                Record::Channel(c) => {
                    let Some(i) = TOPICS.iter().position(|t| *t == c.topic) else {
                        continue;
                    };
                    if c.message_encoding == "json" {
                        return Err(RecordingError::OldFormat(self.what.clone()));
                    }
                    let (name, enc) = self.schemas.get(&c.schema_id).cloned().unwrap_or_default();
                    if c.message_encoding != ENCODING || name != SCHEMAS[i] {
                        return Err(RecordingError::Format {
                            what: format!("{} ({})", self.what, c.topic),
                            why: format!(
                                "messages are {:?} of schema {name:?}, not {ENCODING} {}",
                                c.message_encoding, SCHEMAS[i]
                            ),
                        });
                    }
                    self.topics
                        .insert(c.topic.clone(), (name, enc, c.message_encoding.clone()));
                    self.channels.insert(c.id, i);
                }
                Record::Metadata(m) if m.name == SCENARIO_METADATA => {
                    if let (Some(p), Some(t)) = (m.metadata.get("path"), m.metadata.get("text")) {
                        self.scenario = Some((p.clone(), t.clone()));
                    }
                }
                Record::Message { header, data } => {
                    let Some(&i) = self.channels.get(&header.channel_id) else {
                        continue;
                    };
                    let w = &self.what;
                    return Ok(Some(match i {
                        0 => Message::Sample(decode(w, i, &data)?),
                        1 => Message::Command(decode(w, i, &data)?),
                        2 => Message::Telemetry(decode(w, i, &data)?),
                        3 => Message::Truth(decode(w, i, &data)?),
                        4 => Message::ParamChange(decode(w, i, &data)?),
                        5 => Message::Event(decode(w, i, &data)?),
                        _ => Message::SettingsChange(decode(w, i, &data)?),
                    }));
                }
                _ => {}
            }
        }
    }
}

impl<R: Read> Iterator for Reader<R> {
    type Item = Result<Message, RecordingError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        let r = self.next_message().transpose();
        // After an error the reader's state is unknown: stop there.
        if !matches!(r, Some(Ok(_))) {
            self.done = true;
        }
        r
    }
}

/// A whole recording read into memory (tests and small tools; replay streams with [`Reader`]).
#[derive(Debug, Clone, Default)]
pub struct Recording {
    /// (path, text) of the scenario, if stored.
    pub scenario: Option<(String, String)>,
    pub samples: Vec<pb::Sample>,
    pub commands: Vec<pb::Command>,
    pub telemetry: Vec<pb::Telemetry>,
    pub truth: Vec<pb::Truth>,
    pub param_changes: Vec<pb::ParamChange>,
    pub events: Vec<pb::Event>,
    pub settings_changes: Vec<pb::SettingsChange>,
    /// Channel topic → (schema name, schema encoding, message encoding).
    pub channels: BTreeMap<String, (String, String, String)>,
    /// Every message in file order.
    pub messages: Vec<Message>,
}

impl Recording {
    /// Reads all of `path`.
    pub fn open(path: &Path) -> Result<Self, RecordingError> {
        let mut rd = Reader::open(path)?;
        let mut r = Recording::default();
        for m in rd.by_ref() {
            let m = m?;
            match &m {
                Message::Sample(x) => r.samples.push(x.clone()),
                Message::Command(x) => r.commands.push(x.clone()),
                Message::Telemetry(x) => r.telemetry.push(x.clone()),
                Message::Truth(x) => r.truth.push(x.clone()),
                Message::ParamChange(x) => r.param_changes.push(*x),
                Message::Event(x) => r.events.push(x.clone()),
                Message::SettingsChange(x) => r.settings_changes.push(x.clone()),
            }
            r.messages.push(m);
        }
        r.scenario = rd.scenario.take();
        r.channels = std::mem::take(&mut rd.topics);
        Ok(r)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::{Command, Sample, Telemetry, Truth, MAX_JOINTS};

    fn dir(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("rec-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn every_stream_round_trips_with_only_the_joints_in_use_and_exact_where_replay_needs_it() {
        let d = dir("rt");
        let path = d.join("r.mcap");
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
            rec.put(&Wire::Sample(s)).unwrap();
            let mut c = Command {
                k,
                n: 3,
                send_ns: s.publish_ns + 50_000,
                ..Command::default()
            };
            c.tau[..3].copy_from_slice(&[1.0, 2.0 / 7.0, -3e-300]);
            rec.put(&Wire::Command(c)).unwrap();
            let mut t = Telemetry {
                k,
                n: 3,
                t_k_ns: s.t_k_ns,
                cond: f64::INFINITY,
                lost: 2,
                after_gap: 9,
                ..Telemetry::default()
            };
            t.m_bar[MAX_JOINTS + 2] = 4.5; // M̄23
            rec.put(&Wire::Telemetry(t)).unwrap();
            rec.put(&Wire::Truth(Truth {
                k,
                n: 3,
                t_k_ns: s.t_k_ns,
                ..Truth::default()
            }))
            .unwrap();
        }
        rec.put(&Wire::ParamChange(pb::ParamChange {
            k: 50,
            t: 0.05,
            from_epoch: 0,
            to_epoch: 1,
        }))
        .unwrap();
        rec.put(&Wire::Event(pb::Event {
            k: 7,
            t: 0.007,
            kind: "miss".into(),
            text: "x".into(),
        }))
        .unwrap();
        assert_eq!(rec.finish().unwrap(), 402);
        let r = Recording::open(&path).unwrap();
        assert_eq!(r.scenario, Some(("s.toml".into(), "name = \"x\"\n".into())));
        assert_eq!(
            (
                r.samples.len(),
                r.commands.len(),
                r.telemetry.len(),
                r.truth.len()
            ),
            (100, 100, 100, 100)
        );
        assert_eq!(&r.samples[10].q[..2], &[1.0, -1.0 / 3.0]);
        assert!(r.samples[10].q[2].is_nan() && r.samples[10].q.len() == 3);
        // bit-exact doubles
        assert_eq!(r.commands[3].tau, vec![1.0, 2.0 / 7.0, -3e-300]);
        assert_eq!(r.telemetry[0].m_bar.len(), 9);
        assert_eq!(
            (
                r.telemetry[0].m_bar[5],
                r.telemetry[0].cond,
                r.telemetry[0].lost,
                r.telemetry[0].after_gap
            ),
            (4.5, f32::INFINITY, 2, 9)
        );
        assert!(r.samples.iter().map(|s| s.k).eq(0..100));
        let back = r.samples[10].to_wire();
        assert!(back.q[2].is_nan() && back.q[1] == -1.0 / 3.0 && back.n == 3);
        assert_eq!(r.param_changes.len(), 1);
        assert_eq!(r.events[0].kind, "miss");
        // file order is arrival order
        assert!(matches!(r.messages[0], Message::Sample(_)));
        assert!(matches!(r.messages[1], Message::Command(_)));
        for (t, s) in TOPICS.iter().zip(SCHEMAS) {
            let (schema, enc, msg) = &r.channels[*t];
            assert_eq!(
                (schema.as_str(), enc.as_str(), msg.as_str()),
                (s, "protobuf", "protobuf")
            );
        }
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_file_that_is_not_ours_or_of_the_json_format_is_refused_clearly() {
        let d = dir("bad");
        let junk = d.join("junk.mcap");
        std::fs::write(&junk, b"not an mcap file at all").unwrap();
        let e = Recording::open(&junk).unwrap_err();
        assert!(matches!(e, RecordingError::Mcap(_)), "{e}");
        // The format of earlier versions: JSON messages on the same topics.
        let old = d.join("old.mcap");
        let mut w = mcap::Writer::new(BufWriter::new(File::create(&old).unwrap())).unwrap();
        let sid = w.add_schema("ramp.Sample", "jsonschema", b"{}").unwrap();
        let ch = w
            .add_channel(sid, TOPICS[0], "json", &BTreeMap::new())
            .unwrap();
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: ch,
                sequence: 1,
                log_time: 0,
                publish_time: 0,
            },
            br#"{"k":0}"#,
        )
        .unwrap();
        w.finish().unwrap();
        drop(w);
        let e = Recording::open(&old).unwrap_err();
        assert!(matches!(e, RecordingError::OldFormat(_)), "{e}");
        assert!(e.to_string().contains("earlier version"), "{e}");
        // A truncated recording: an error, never a silent short read.
        let good = d.join("good.mcap");
        let mut rec = Recorder::create(&good, 0, None).unwrap();
        for k in 0..5000u64 {
            rec.put(&Wire::Sample(Sample {
                k,
                n: 2,
                ..Sample::default()
            }))
            .unwrap();
        }
        rec.finish().unwrap();
        let bytes = std::fs::read(&good).unwrap();
        let cut = d.join("cut.mcap");
        std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
        assert!(Recording::open(&cut).is_err());
        std::fs::remove_dir_all(&d).unwrap();
    }
}
