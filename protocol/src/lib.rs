//! The contract between the plant, controller and monitor processes.
//!
//! Every message is `#[repr(C)]`, fixed size and self-contained (no heap, no pointers), so iceoryx2
//! can move it zero-copy between processes. Arrays are sized for [`MAX_JOINTS`] joints with a
//! joint-count field `n`, so a 7-joint arm needs no protocol change. Matrices are row-major
//! `[f64; MAX_JOINTS * MAX_JOINTS]` with row stride [`MAX_JOINTS`].
//!
//! Times are nanoseconds on `CLOCK_MONOTONIC`, which all processes of one machine share. Every
//! latency is measured from the scheduled tick time `t_k_ns` (docs/design.md §1), never from when a process
//! happened to wake, so a stall can never hide.
//!
//! No IPC happens here: service names, deployment paths and QoS live in the `transport` crate.

use iceoryx2::prelude::ZeroCopySend;

/// The sample period Ts, ns. Fixed: the estimator's weights, the timing contract and every
/// report assume 1 ms (docs/design.md §1).
pub const PERIOD_NS: u64 = 1_000_000;
/// The sample period Ts, s.
pub const PERIOD_S: f64 = 1e-3;

pub mod layout;
pub mod liveness;
pub mod streams;

/// Largest number of joints a message can carry.
pub const MAX_JOINTS: usize = 8;
/// Entries of a row-major `MAX_JOINTS × MAX_JOINTS` matrix.
pub const MAT: usize = MAX_JOINTS * MAX_JOINTS;

/// Longest parameter name in a request, bytes (ASCII, zero padded).
pub const PARAM_NAME_LEN: usize = 24;
/// Most parameters one request can set or get.
pub const MAX_PARAMS: usize = 32;
/// Longest reason text in a response, bytes (UTF-8, zero padded).
pub const REASON_LEN: usize = 512;
/// Longest settings text (TOML) in a settings request or response, bytes.
pub const SETTINGS_LEN: usize = 4096;

/// A message that does not fit the process that received it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WireError {
    /// The message carries `got` joints; this process was started for `expected`.
    JointCount { expected: u32, got: u32 },
}

impl std::fmt::Display for WireError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            WireError::JointCount { expected, got } => write!(
                f,
                "message for {got} joints, this process drives {expected}"
            ),
        }
    }
}
impl std::error::Error for WireError {}

/// Checks a message's joint count against the process's.
#[inline]
pub fn check_joints(expected: usize, got: u32) -> Result<(), WireError> {
    if got as usize == expected {
        Ok(())
    } else {
        Err(WireError::JointCount {
            expected: expected as u32,
            got,
        })
    }
}

/// Bits of [`Sample::flags`], [`Truth::flags`] and [`Command::flags`].
pub mod flags {
    /// Plant: command k−1 did not arrive within its budget; the plant held the previous command.
    pub const MISSED: u32 = 1 << 0;
    /// Plant: K consecutive misses; the safe torque τ = −D q̇ was applied.
    pub const SAFE_TORQUE: u32 = 1 << 1;
    /// Plant: a parameter change took effect at this sample.
    pub const PARAM_CHANGE: u32 = 1 << 2;
    /// Plant: a command carried a non-finite torque and was replaced by the held command.
    pub const BAD_COMMAND: u32 = 1 << 3;
    /// Plant: the last cycle of this run (its scenario's end, or a stop signal). A plant whose
    /// streams stop without it died.
    pub const END_OF_RUN: u32 = 1 << 4;
    /// Plant: the torque applied over the interval before this sample was clipped to a joint's
    /// effort limit (the URDF's `<limit effort>`); the measured τ is the clipped one.
    pub const SATURATED: u32 = 1 << 5;
    /// Plant: at this sample a joint is outside its position range (the URDF's `<limit lower
    /// upper>`). Reported only: no hard stop is simulated.
    pub const OUT_OF_RANGE: u32 = 1 << 6;
    /// Controller: the sample had a non-finite value; the previous measurement was reused.
    pub const NON_FINITE_SAMPLE: u32 = 1 << 8;
    /// Controller: a gap in sequence numbers (lost samples) before this one.
    pub const SEQ_GAP: u32 = 1 << 9;
    /// Controller: nothing could be learned from the window (not even N̄); previous estimate
    /// kept.
    pub const ILL_CONDITIONED: u32 = 1 << 10;
    /// Controller: the window did not determine M̄ (its condition above `max_cond`); M̄ was kept
    /// and N̄ re-estimated given it. (ILL_CONDITIONED: not even N̄ could be.)
    pub const M_HELD: u32 = 1 << 17;
    /// Controller: the first command under new settings (a `controller set`, a timeline entry).
    pub const SETTINGS_CHANGE: u32 = 1 << 18;
    /// Controller: commissioning, the loop not closed yet: the command is the scale finder's
    /// hold and probe (`controller::commission`), not the law's.
    pub const COMMISSIONING: u32 = 1 << 19;
    /// Controller, on the first command after commissioning: some joint did not answer its
    /// probes within the finder's blocks (sensor noise swamped every probe it could safely
    /// apply), so its scale is only the lower bound the largest probe left: set `initial_m`.
    pub const SCALE_UNMEASURED: u32 = 1 << 20;
    /// Controller: the raw solve was non-finite; previous estimate kept.
    pub const NON_FINITE_SOLVE: u32 = 1 << 11;
    /// Controller: the bounded increase step clipped at least one parameter this cycle.
    pub const STEP_CLIPPED: u32 = 1 << 12;
    /// Controller: M̄ was lifted to the eigenvalue floor to stay positive definite.
    pub const EIG_FLOOR: u32 = 1 << 13;
    /// Controller: the window is not full yet (M̄ = I, N̄ = 0).
    pub const WARMING_UP: u32 = 1 << 14;
    /// Controller: at least one torque hit its limit.
    pub const TORQUE_LIMIT: u32 = 1 << 15;
    /// Controller: the torque came out non-finite and was replaced by zero (never expected).
    pub const NON_FINITE_TORQUE: u32 = 1 << 16;
    /// Monitor (signals only): the controller's telemetry of this cycle never arrived; the
    /// controller columns of the row are empty (NaN).
    pub const NO_TELEMETRY: u32 = 1 << 24;
}

/// What the plant's sensors measured at t_k (plant → controller, monitor).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("ramp::Sample/v1")]
pub struct Sample {
    /// Sequence number k.
    pub k: u64,
    /// Scheduled time t_k = t_0 + k·Ts.
    pub t_k_ns: u64,
    /// When the plant published the sample.
    pub publish_ns: u64,
    /// Number of joints in use.
    pub n: u32,
    /// [`flags`] bits.
    pub flags: u32,
    /// Measured joint positions at t_k, rad.
    pub q: [f64; MAX_JOINTS],
    /// Measured joint velocities at t_k, rad/s.
    pub qd: [f64; MAX_JOINTS],
    /// Measured joint torques, Nm, of the interval [t_{k−1}, t_k) (zero-order held).
    pub tau: [f64; MAX_JOINTS],
}

/// The torque to apply over [t_k, t_{k+1}) (controller → plant).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("ramp::Command/v1")]
pub struct Command {
    /// The sample k this command answers.
    pub k: u64,
    /// When the controller received sample k.
    pub recv_ns: u64,
    /// When its computation was done.
    pub compute_ns: u64,
    /// When the command was handed to iceoryx2.
    pub send_ns: u64,
    pub n: u32,
    pub flags: u32,
    /// Joint torques, Nm.
    pub tau: [f64; MAX_JOINTS],
}

/// What the controller thought in cycle k (controller → monitor).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("ramp::Telemetry/v3")]
pub struct Telemetry {
    pub k: u64,
    pub t_k_ns: u64,
    /// When sample k arrived at the controller.
    pub recv_ns: u64,
    /// Time since the previous sample arrived, ns (0 for the first).
    pub interarrival_ns: u64,
    /// Estimate + QR solve time, ns.
    pub estimate_ns: u64,
    /// Whole cycle, sample received → command sent, ns.
    pub cycle_ns: u64,
    pub n: u32,
    pub flags: u32,
    /// Samples lost (gaps in k) since the previous command: the controller never received them.
    pub lost: u32,
    /// Samples received since the last gap, up to and including this one (v2; was padding in v1):
    /// the lost ones are the `lost` samples just before the oldest of those.
    pub after_gap: u32,
    pub q_ref: [f64; MAX_JOINTS],
    pub qd_ref: [f64; MAX_JOINTS],
    pub qdd_ref: [f64; MAX_JOINTS],
    /// e = q_measured − q_ref.
    pub e: [f64; MAX_JOINTS],
    pub tau: [f64; MAX_JOINTS],
    /// Estimated M̄, row-major, stride MAX_JOINTS (the scheme's estimate; under mf's time-delay
    /// N̄ the law uses `m_factor` times it).
    pub m_bar: [f64; MAT],
    /// The N̄ the law used at the current sample (the window's N̄0 + N̄1·T, or the scheme's).
    pub n_bar: [f64; MAX_JOINTS],
    /// Condition number estimate of the column-scaled LS matrix.
    pub cond: f64,
    /// Relative residual ‖A x − b‖ / ‖b‖ of the raw solve.
    pub residual: f64,
    /// (v3) How many joint-space directions of M̄ the estimator's window determined, 0..=n: n when
    /// M̄ was identified in full, fewer when the window excites only some directions (then the
    /// solve is ILL_CONDITIONED or holds M̄), 0 while warming up and for schemes that estimate no M̄.
    pub m_rank: u32,
    /// (v3) Zero; keeps the size a multiple of 8.
    pub reserved: u32,
}

/// Ground truth of cycle k (plant → monitor only; the controller never sees it), published once
/// the plant has applied cycle k's torque. `flags` says what happened to command k
/// ([`flags::MISSED`], [`flags::SAFE_TORQUE`], ...).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("ramp::Truth/v1")]
pub struct Truth {
    pub k: u64,
    pub t_k_ns: u64,
    /// When the plant woke for tick k.
    pub wake_ns: u64,
    /// When sample k was published.
    pub publish_ns: u64,
    /// Arrival at the plant of command k (0: it missed its budget).
    pub cmd_arrival_ns: u64,
    /// When the plant had applied the torque of cycle k (after integrating its interval).
    pub applied_ns: u64,
    /// Parameter epoch: increments at every accepted parameter change.
    pub epoch: u64,
    /// Deadline misses so far.
    pub misses: u64,
    pub n: u32,
    pub flags: u32,
    /// True joint positions and velocities at t_k.
    pub q: [f64; MAX_JOINTS],
    pub qd: [f64; MAX_JOINTS],
    /// True torque applied over [t_k, t_{k+1}) (command k, the held one, or the safe torque).
    pub tau: [f64; MAX_JOINTS],
    /// True M(q) at t_k, row-major.
    pub m: [f64; MAT],
    /// True N(q, q̇) = C q̇ + Q + τf at t_k.
    pub n_vec: [f64; MAX_JOINTS],
}

/// What a parameter request asks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
#[type_name("ramp::ParamOp/v1")]
pub enum ParamOp {
    /// Read the named parameters (all when `count == 0`).
    Get = 0,
    /// Validate and apply all named values, or none.
    Set = 1,
    /// What became of the earlier request `id` (a client whose wait ran out asks this before
    /// it reports anything, so it never reports a failure for a change that was applied).
    Outcome = 2,
}

/// A parameter request to the running plant (CLI / launcher → plant).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("ramp::ParamRequest/v1")]
pub struct ParamRequest {
    pub op: ParamOp,
    pub count: u32,
    /// Chosen by the client, unique per request; the plant answers each id at most once and
    /// remembers recent outcomes by it.
    pub id: u64,
    pub names: [[u8; PARAM_NAME_LEN]; MAX_PARAMS],
    pub values: [f64; MAX_PARAMS],
}

/// The plant's answer.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("ramp::ParamResponse/v1")]
pub struct ParamResponse {
    /// 1 when accepted (for a get: when every name was known).
    pub accepted: u32,
    pub count: u32,
    /// The id of the request this answers (for an outcome query: the id asked about).
    pub id: u64,
    /// For an outcome query: 1 when the plant has handled that id (then `accepted`, `epoch`,
    /// `effective_k` are its outcome), 0 when it never saw it. 1 for every other answer.
    pub known: u32,
    pub _pad: u32,
    /// The sequence number k from which the change holds (for a get: the current k).
    pub effective_k: u64,
    /// The parameter epoch after the request.
    pub epoch: u64,
    pub names: [[u8; PARAM_NAME_LEN]; MAX_PARAMS],
    pub values: [f64; MAX_PARAMS],
    /// Why the request was rejected (empty when accepted).
    pub reason: [u8; REASON_LEN],
}

/// A settings request to the running controller (CLI / launcher → controller): `Get` the
/// settings in force, `Set` the TOML keys of `[controller]` in `text` (all or none), or the
/// `Outcome` of an earlier request by id.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("ramp::SettingsRequest/v1")]
pub struct SettingsRequest {
    pub op: ParamOp,
    pub _pad: u32,
    /// Chosen by the client, unique per request (as [`ParamRequest::id`]).
    pub id: u64,
    /// For a set: the keys and values, as TOML (`gains.pole = 30`), UTF-8, zero padded.
    pub text: [u8; SETTINGS_LEN],
}

/// The controller's answer.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("ramp::SettingsResponse/v1")]
pub struct SettingsResponse {
    /// 1 when accepted (a get is always accepted).
    pub accepted: u32,
    /// For an outcome query: 1 when the controller has handled that id, 0 when it never saw
    /// it. 1 for every other answer.
    pub known: u32,
    pub id: u64,
    /// The sample k from which the settings hold (for a get: the next k).
    pub effective_k: u64,
    /// Why the request was refused (empty when accepted).
    pub reason: [u8; REASON_LEN],
    /// The whole `[controller]` in force after the request, as TOML.
    pub text: [u8; SETTINGS_LEN],
}

/// A settings change as the controller installed it (controller → monitor): the TOML the set
/// named (not the whole `[controller]`: a change that does not name `initial_m` keeps the M̄ in
/// force), holding from sample k. The monitor records it, so that `monitor replay` installs
/// the same change at the same k.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("ramp::SettingsChange/v1")]
pub struct SettingsChange {
    /// The first sample k observed under the new settings.
    pub k: u64,
    /// The keys and values of the set, as TOML, UTF-8, zero padded.
    pub text: [u8; SETTINGS_LEN],
}

impl Default for SettingsChange {
    fn default() -> Self {
        Self {
            k: 0,
            text: [0; SETTINGS_LEN],
        }
    }
}

impl Default for SettingsRequest {
    fn default() -> Self {
        Self {
            op: ParamOp::Get,
            _pad: 0,
            id: 0,
            text: [0; SETTINGS_LEN],
        }
    }
}

impl Default for SettingsResponse {
    fn default() -> Self {
        Self {
            accepted: 0,
            known: 1,
            id: 0,
            effective_k: 0,
            reason: [0; REASON_LEN],
            text: [0; SETTINGS_LEN],
        }
    }
}

impl Default for Sample {
    fn default() -> Self {
        Self {
            k: 0,
            t_k_ns: 0,
            publish_ns: 0,
            n: 0,
            flags: 0,
            q: [0.0; MAX_JOINTS],
            qd: [0.0; MAX_JOINTS],
            tau: [0.0; MAX_JOINTS],
        }
    }
}

impl Default for Command {
    fn default() -> Self {
        Self {
            k: 0,
            recv_ns: 0,
            compute_ns: 0,
            send_ns: 0,
            n: 0,
            flags: 0,
            tau: [0.0; MAX_JOINTS],
        }
    }
}

impl Default for Telemetry {
    fn default() -> Self {
        Self {
            k: 0,
            t_k_ns: 0,
            recv_ns: 0,
            interarrival_ns: 0,
            estimate_ns: 0,
            cycle_ns: 0,
            n: 0,
            flags: 0,
            lost: 0,
            after_gap: 0,
            q_ref: [0.0; MAX_JOINTS],
            qd_ref: [0.0; MAX_JOINTS],
            qdd_ref: [0.0; MAX_JOINTS],
            e: [0.0; MAX_JOINTS],
            tau: [0.0; MAX_JOINTS],
            m_bar: [0.0; MAT],
            n_bar: [0.0; MAX_JOINTS],
            cond: 0.0,
            residual: 0.0,
            m_rank: 0,
            reserved: 0,
        }
    }
}

impl Default for Truth {
    fn default() -> Self {
        Self {
            k: 0,
            t_k_ns: 0,
            wake_ns: 0,
            publish_ns: 0,
            cmd_arrival_ns: 0,
            applied_ns: 0,
            epoch: 0,
            misses: 0,
            n: 0,
            flags: 0,
            q: [0.0; MAX_JOINTS],
            qd: [0.0; MAX_JOINTS],
            tau: [0.0; MAX_JOINTS],
            m: [0.0; MAT],
            n_vec: [0.0; MAX_JOINTS],
        }
    }
}

impl Default for ParamRequest {
    fn default() -> Self {
        Self {
            op: ParamOp::Get,
            count: 0,
            id: 0,
            names: [[0; PARAM_NAME_LEN]; MAX_PARAMS],
            values: [0.0; MAX_PARAMS],
        }
    }
}

impl Default for ParamResponse {
    fn default() -> Self {
        Self {
            accepted: 0,
            count: 0,
            id: 0,
            known: 1,
            _pad: 0,
            effective_k: 0,
            epoch: 0,
            names: [[0; PARAM_NAME_LEN]; MAX_PARAMS],
            values: [0.0; MAX_PARAMS],
            reason: [0; REASON_LEN],
        }
    }
}

/// Writes `s` into a fixed zero-padded buffer, truncated at a char boundary; returns bytes written.
pub fn write_str<const L: usize>(buf: &mut [u8; L], s: &str) -> usize {
    *buf = [0; L];
    let mut end = s.len().min(L);
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    buf[..end].copy_from_slice(&s.as_bytes()[..end]);
    end
}

/// Reads a zero-padded buffer back as text (invalid UTF-8 is cut at the first bad byte).
pub fn read_str(buf: &[u8]) -> &str {
    let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
    match std::str::from_utf8(&buf[..end]) {
        Ok(s) => s,
        Err(e) => std::str::from_utf8(&buf[..e.valid_up_to()]).unwrap_or(""),
    }
}

/// The 64-byte message of `monitor bench`'s transport ping-pong.
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("ramp::BenchPing/v1")]
pub struct BenchPing {
    pub seq: u64,
    pub t_ns: u64,
    pub pad: [u64; 6],
}

/// Runs `$body` with `$N` a `const usize` equal to the run-time joint count `$n` (1 to
/// [`MAX_JOINTS`]), so generic code for N joints can be picked at start-up; `$other` otherwise.
///
/// ```
/// fn zeros<const N: usize>() -> usize { [0.0f64; N].len() }
/// let n = 7;
/// assert_eq!(protocol::with_joints!(n, N => zeros::<N>(), else 0), 7);
/// assert_eq!(protocol::with_joints!(9, N => zeros::<N>(), else 0), 0);
/// ```
#[macro_export]
macro_rules! with_joints {
    ($n:expr, $N:ident => $body:expr, else $other:expr) => {
        match $n {
            1 => {
                const $N: usize = 1;
                $body
            }
            2 => {
                const $N: usize = 2;
                $body
            }
            3 => {
                const $N: usize = 3;
                $body
            }
            4 => {
                const $N: usize = 4;
                $body
            }
            5 => {
                const $N: usize = 5;
                $body
            }
            6 => {
                const $N: usize = 6;
                $body
            }
            7 => {
                const $N: usize = 7;
                $body
            }
            8 => {
                const $N: usize = 8;
                $body
            }
            _ => $other,
        }
    };
}

#[cfg(test)]
mod joints_dispatch {
    #[test]
    fn every_wire_joint_count_has_an_arm_of_the_macro() {
        fn n<const N: usize>() -> usize {
            N
        }
        for k in 0..=crate::MAX_JOINTS + 1 {
            let got = crate::with_joints!(k, J => n::<J>(), else 0);
            let want = if (1..=crate::MAX_JOINTS).contains(&k) {
                k
            } else {
                0
            };
            assert_eq!(got, want);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strings_round_trip_and_truncate_on_char_boundary() {
        let mut b = [0u8; 6];
        assert_eq!(write_str(&mut b, "ZZ1R"), 4);
        assert_eq!(read_str(&b), "ZZ1R");
        // "aaaaé" is 6 bytes (é = 2 bytes); "aaaaaé" is 7 and must cut before é.
        write_str(&mut b, "aaaaaé");
        assert_eq!(read_str(&b), "aaaaa");
    }

    #[test]
    fn messages_are_fixed_size_and_8_byte_aligned() {
        assert_eq!(std::mem::align_of::<Sample>(), 8);
        assert_eq!(
            std::mem::size_of::<Sample>(),
            8 * 3 + 8 + 3 * 8 * MAX_JOINTS
        );
        assert_eq!(std::mem::align_of::<Truth>(), 8);
    }
}
