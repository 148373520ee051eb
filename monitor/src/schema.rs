//! The streams as protobuf messages (`proto/ramp.proto`): what `recording.mcap` holds and what
//! the live view (`--foxglove`) serves, with the same schema and the same topic names.
//!
//! Why prost and a `.proto` kept in the repository, not the Foxglove SDK's derive: the `.proto`
//! is the published contract (any language compiles it; Python reads it straight from the
//! recording), and protobuf's field numbers give schema evolution: fields are only added, so an
//! old reader skips what it does not know and a new one reads old recordings. The derive makes
//! no such promise across versions.
//!
//! [`Encoder`] turns a wire message into its topic, its MCAP times and its bytes, once, for every
//! sink: the recorder and the live view log the same bytes.

use protocol::streams::{COMMANDS, SAMPLES, SETTINGS_CHANGES, TELEMETRY, TRUTH};
use protocol::{Command, Sample, Telemetry, Truth, MAX_JOINTS};

/// The generated message types (`ramp.Sample`, `ramp.Command`, ...).
pub mod pb {
    include!(concat!(env!("OUT_DIR"), "/ramp.rs"));
}

/// The encoded `FileDescriptorSet` of `ramp.proto`: the schema data of every channel.
pub const FILE_DESCRIPTOR_SET: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/ramp.fds"));

/// Schema encoding and message encoding of every channel.
pub const ENCODING: &str = "protobuf";

/// The channel topics, in channel order: the wire's streams ([`protocol::streams`]) and the
/// monitor's own two (what the event log registered: parameter changes and events).
pub const TOPICS: [&str; 7] = [
    SAMPLES.topic,
    COMMANDS.topic,
    TELEMETRY.topic,
    TRUTH.topic,
    "/ramp/param_changes",
    "/ramp/events",
    SETTINGS_CHANGES.topic,
];

/// The message type of each topic (the protobuf full name, which is the schema name).
pub const SCHEMAS: [&str; 7] = [
    SAMPLES.schema,
    COMMANDS.schema,
    TELEMETRY.schema,
    TRUTH.schema,
    "ramp.ParamChange",
    "ramp.Event",
    SETTINGS_CHANGES.schema,
];

fn joints(n: u32) -> usize {
    (n as usize).min(MAX_JOINTS)
}

/// n×n row-major out of the wire's MAX_JOINTS-strided matrix, as f32.
fn mat32(m: &[f64], n: usize) -> Vec<f32> {
    (0..n * n)
        .map(|i| m[(i / n) * MAX_JOINTS + i % n] as f32)
        .collect()
}

fn f32s(v: &[f64]) -> Vec<f32> {
    v.iter().map(|x| *x as f32).collect()
}

impl pb::Sample {
    pub fn of(s: &Sample) -> Self {
        let n = joints(s.n);
        Self {
            k: s.k,
            t_k_ns: s.t_k_ns,
            publish_ns: s.publish_ns,
            n: s.n,
            flags: s.flags,
            q: s.q[..n].to_vec(),
            qd: s.qd[..n].to_vec(),
            tau: s.tau[..n].to_vec(),
        }
    }

    /// Back to the wire type, bit for bit (joints beyond those recorded are 0, as the wire's
    /// padding is).
    pub fn to_wire(&self) -> Sample {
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
                *d = *v;
            }
        }
        s
    }
}

impl pb::Command {
    pub fn of(c: &Command) -> Self {
        Self {
            k: c.k,
            recv_ns: c.recv_ns,
            compute_ns: c.compute_ns,
            send_ns: c.send_ns,
            n: c.n,
            flags: c.flags,
            tau: c.tau[..joints(c.n)].to_vec(),
        }
    }
}

impl pb::Telemetry {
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
            q_ref: f32s(&t.q_ref[..n]),
            qd_ref: f32s(&t.qd_ref[..n]),
            qdd_ref: f32s(&t.qdd_ref[..n]),
            e: f32s(&t.e[..n]),
            tau: f32s(&t.tau[..n]),
            m_bar: mat32(&t.m_bar, n),
            n_bar: f32s(&t.n_bar[..n]),
            cond: t.cond as f32,
            residual: t.residual as f32,
            m_rank: t.m_rank,
        }
    }
}

impl pb::Truth {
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
            q: f32s(&g.q[..n]),
            qd: f32s(&g.qd[..n]),
            tau: f32s(&g.tau[..n]),
            m: mat32(&g.m, n),
            n_vec: f32s(&g.n_vec[..n]),
        }
    }
}

impl pb::SettingsChange {
    /// The wire's change (its text up to the first zero byte).
    pub fn of(c: &protocol::SettingsChange) -> Self {
        Self {
            k: c.k,
            t: c.k as f64 * protocol::PERIOD_S,
            text: protocol::read_str(&c.text).to_string(),
        }
    }
}

/// A message on its way to the recording and the live view, as the monitor received it.
#[derive(Debug, Clone)]
pub enum Wire {
    Sample(Sample),
    Command(Command),
    Telemetry(Telemetry),
    Truth(Truth),
    ParamChange(pb::ParamChange),
    Event(pb::Event),
    SettingsChange(pb::SettingsChange),
}

/// One encoded message: its topic (index into [`TOPICS`]), its MCAP log and publish times (wall
/// clock, ns since the Unix epoch) and its protobuf bytes.
#[derive(Debug, Clone, Copy)]
pub struct Encoded<'a> {
    pub topic: usize,
    pub log_ns: u64,
    pub publish_ns: u64,
    pub data: &'a [u8],
}

/// Encodes wire messages into one reused buffer, and stamps them.
///
/// Each message is logged at its cycle's t_k and published at its sender's publish time, both
/// mapped from CLOCK_MONOTONIC to the wall clock of the run's start, so the tools show real
/// dates. A command has no t_k of its own: it is logged at its cycle's, t_k of k = 0 plus k
/// periods.
#[derive(Debug, Clone, Default)]
pub struct Encoder {
    buf: Vec<u8>,
    /// wall − monotonic, ns.
    offset_ns: i128,
    /// Sender time of cycle k = 0.
    t0_ns: Option<u64>,
}

impl Encoder {
    /// `offset_ns` maps CLOCK_MONOTONIC to the wall clock (wall − monotonic).
    pub fn new(offset_ns: i128) -> Self {
        Self {
            buf: Vec::with_capacity(4096),
            offset_ns,
            t0_ns: None,
        }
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

    fn put(
        &mut self,
        m: &impl prost::Message,
        topic: usize,
        log_ns: u64,
        publish_ns: u64,
    ) -> Encoded<'_> {
        self.buf.clear();
        // Encoding into a Vec cannot run out of room (it grows).
        let _ = m.encode(&mut self.buf);
        Encoded {
            topic,
            log_ns,
            publish_ns,
            data: &self.buf,
        }
    }

    pub fn encode(&mut self, w: &Wire) -> Encoded<'_> {
        match w {
            Wire::Sample(s) => {
                if self.t0_ns.is_none() || s.k == 0 {
                    self.t0_ns = Some(
                        s.t_k_ns
                            .saturating_sub(s.k.saturating_mul(protocol::PERIOD_NS)),
                    );
                }
                let (log, p) = (self.wall(s.t_k_ns), self.wall(s.publish_ns));
                self.put(&pb::Sample::of(s), 0, log, p)
            }
            Wire::Command(c) => {
                let (log, p) = (self.log_of_k(c.k, c.send_ns), self.wall(c.send_ns));
                self.put(&pb::Command::of(c), 1, log, p)
            }
            Wire::Telemetry(t) => {
                let (log, p) = (self.wall(t.t_k_ns), self.wall(t.recv_ns + t.cycle_ns));
                self.put(&pb::Telemetry::of(t), 2, log, p)
            }
            Wire::Truth(g) => {
                let (log, p) = (self.wall(g.t_k_ns), self.wall(g.applied_ns));
                self.put(&pb::Truth::of(g), 3, log, p)
            }
            Wire::ParamChange(c) => {
                let log = self.log_of_k(c.k, 0);
                self.put(c, 4, log, log)
            }
            Wire::Event(e) => {
                let log = self.log_of_k(e.k, 0);
                self.put(e, 5, log, log)
            }
            Wire::SettingsChange(c) => {
                let log = self.log_of_k(c.k, 0);
                self.put(c, 6, log, log)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use prost::Message;

    #[test]
    fn the_descriptor_holds_every_schema_and_fields_keep_the_wire_names() {
        let fds = prost_types::FileDescriptorSet::decode(FILE_DESCRIPTOR_SET).unwrap();
        let file = &fds.file[0];
        assert_eq!(file.package(), "ramp");
        for s in SCHEMAS {
            let name = s.strip_prefix("ramp.").unwrap();
            assert!(file.message_type.iter().any(|m| m.name() == name), "{s}");
        }
        let sample = file
            .message_type
            .iter()
            .find(|m| m.name() == "Sample")
            .unwrap();
        let names: Vec<&str> = sample.field.iter().map(|f| f.name()).collect();
        assert_eq!(
            names,
            ["k", "t_k_ns", "publish_ns", "n", "flags", "q", "qd", "tau"]
        );
    }

    #[test]
    fn a_sample_round_trips_bit_for_bit_nan_included_and_only_its_joints() {
        let mut s = Sample {
            k: 7,
            t_k_ns: 123,
            n: 3,
            flags: 5,
            ..Sample::default()
        };
        let nan = f64::from_bits(0x7ff8_0000_dead_beef);
        s.q[..3].copy_from_slice(&[0.1, -1.0 / 3.0, nan]);
        s.q[3] = 99.0; // padding: not carried
        let mut enc = Encoder::new(1_000);
        let e = enc.encode(&Wire::Sample(s));
        assert_eq!((e.topic, e.log_ns), (0, 1_123));
        let back = pb::Sample::decode(e.data).unwrap();
        assert_eq!(back.q.len(), 3);
        let w = back.to_wire();
        assert_eq!(w.q[2].to_bits(), nan.to_bits());
        assert_eq!((w.q[1], w.q[3], w.k, w.flags), (-1.0 / 3.0, 0.0, 7, 5));
    }

    #[test]
    fn matrices_are_n_by_n_row_major_and_commands_are_logged_at_their_cycle() {
        let mut t = Telemetry {
            k: 4,
            n: 3,
            ..Telemetry::default()
        };
        t.m_bar[MAX_JOINTS + 2] = 4.5; // M̄23
        let m = pb::Telemetry::of(&t);
        assert_eq!((m.m_bar.len(), m.m_bar[5]), (9, 4.5));
        let mut enc = Encoder::new(0);
        enc.encode(&Wire::Sample(Sample {
            k: 2,
            t_k_ns: 10_000_000,
            ..Sample::default()
        }));
        let c = Command {
            k: 5,
            send_ns: 1,
            ..Command::default()
        };
        // t0 = 10 ms − 2 periods = 8 ms; cycle 5 is at 13 ms
        assert_eq!(enc.encode(&Wire::Command(c)).log_ns, 13_000_000);
    }
}
