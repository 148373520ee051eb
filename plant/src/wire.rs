//! The plant's side of the wire: sample k and truth k out, command k in. Pure copies between
//! the `#[repr(C)]` messages (sized for `MAX_JOINTS`) and the plant's N-joint types; the process
//! shell stamps the times. A command for another joint count is refused, never truncated.

use crate::sim::{Measurement, TruthState};
use protocol::{check_joints, Command, Sample, Truth, WireError, MAX_JOINTS};

/// Sample k: what the sensors measured at t_k.
pub fn sample<const N: usize>(k: u64, t_k_ns: u64, m: &Measurement<N>, flags: u32) -> Sample {
    let mut s = Sample {
        k,
        t_k_ns,
        n: N as u32,
        flags,
        ..Sample::default()
    };
    s.q[..N].copy_from_slice(&m.q);
    s.qd[..N].copy_from_slice(&m.qd);
    s.tau[..N].copy_from_slice(&m.tau);
    s
}

/// The torque of command k.
pub fn command_torque<const N: usize>(c: &Command) -> Result<[f64; N], WireError> {
    check_joints(N, c.n)?;
    let mut tau = [0.0; N];
    tau.copy_from_slice(&c.tau[..N]);
    Ok(tau)
}

/// Truth k: the true state at t_k and the torque applied over [t_k, t_{k+1}). Times, epoch,
/// misses and flags are the caller's.
pub fn truth<const N: usize>(t: &mut Truth, s: &TruthState<N>, applied: &[f64; N]) {
    t.n = N as u32;
    for j in 0..N {
        t.q[j] = s.q[j];
        t.qd[j] = s.qd[j];
        t.n_vec[j] = s.n[j];
        t.tau[j] = applied[j];
        for l in 0..N {
            t.m[j * MAX_JOINTS + l] = s.m[(j, l)];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dynamics::{Matrix, Vector};

    #[test]
    fn sample_command_and_truth_round_trip() {
        let m = Measurement {
            q: [0.1, 0.2],
            qd: [0.3, 0.4],
            tau: [0.5, 0.6],
        };
        let s = sample(5, 77, &m, 3);
        assert_eq!((s.k, s.t_k_ns, s.n, s.flags), (5, 77, 2, 3));
        assert_eq!((s.q[1], s.qd[0], s.tau[1], s.q[2]), (0.2, 0.3, 0.6, 0.0));
        let mut c = Command {
            n: 2,
            ..Command::default()
        };
        c.tau[..3].copy_from_slice(&[1.0, -2.0, 9.0]);
        assert_eq!(command_torque::<2>(&c), Ok([1.0, -2.0]));
        c.n = 3;
        assert_eq!(
            command_torque::<2>(&c),
            Err(WireError::JointCount {
                expected: 2,
                got: 3
            })
        );
        let st = TruthState {
            q: Vector::<2>::new(1.0, 2.0),
            qd: Vector::<2>::new(3.0, 4.0),
            tau: Vector::<2>::zeros(),
            m: Matrix::<2>::new(5.0, 6.0, 6.0, 7.0),
            n: Vector::<2>::new(8.0, 9.0),
        };
        let mut t = Truth::default();
        truth(&mut t, &st, &[10.0, 11.0]);
        assert_eq!(
            (t.n, t.q[1], t.qd[0], t.n_vec[1], t.tau[0]),
            (2, 2.0, 3.0, 9.0, 10.0)
        );
        assert_eq!(
            (t.m[1], t.m[MAX_JOINTS], t.m[MAX_JOINTS + 1]),
            (6.0, 6.0, 7.0)
        );
    }
}
