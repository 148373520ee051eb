//! The controller's side of the wire: sample k in, command k and telemetry k out. Pure copies
//! between the `#[repr(C)]` messages (sized for `MAX_JOINTS`) and the controller's N-joint types;
//! the process shell stamps the times. A sample for another joint count is refused, never
//! truncated.

use crate::cycle::{Observation, Output};
use protocol::{check_joints, Command, Sample, Telemetry, WireError, MAX_JOINTS};

/// Sample k as the controller sees it.
pub fn observation<const N: usize>(s: &Sample) -> Result<Observation<N>, WireError> {
    check_joints(N, s.n)?;
    let mut o = Observation {
        k: s.k,
        q: [0.0; N],
        qd: [0.0; N],
        tau: [0.0; N],
    };
    o.q.copy_from_slice(&s.q[..N]);
    o.qd.copy_from_slice(&s.qd[..N]);
    o.tau.copy_from_slice(&s.tau[..N]);
    Ok(o)
}

/// Times of one cycle at the controller, CLOCK_MONOTONIC ns.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct CycleTimes {
    pub t_k_ns: u64,
    pub recv_ns: u64,
    pub compute_ns: u64,
    pub send_ns: u64,
    pub interarrival_ns: u64,
    pub estimate_ns: u64,
}

/// Command k.
pub fn command<const N: usize>(out: &Output<N>, t: &CycleTimes) -> Command {
    let mut c = Command {
        k: out.k,
        recv_ns: t.recv_ns,
        compute_ns: t.compute_ns,
        send_ns: t.send_ns,
        n: N as u32,
        flags: out.flags,
        ..Command::default()
    };
    c.tau[..N].copy_from_slice(&out.tau);
    c
}

/// Telemetry k (`cycle_ns` = send − receive).
pub fn telemetry<const N: usize>(out: &Output<N>, t: &CycleTimes) -> Telemetry {
    let mut tel = Telemetry {
        k: out.k,
        t_k_ns: t.t_k_ns,
        recv_ns: t.recv_ns,
        interarrival_ns: t.interarrival_ns,
        estimate_ns: t.estimate_ns,
        cycle_ns: t.send_ns.saturating_sub(t.recv_ns),
        n: N as u32,
        flags: out.flags,
        lost: out.lost,
        after_gap: out.after_gap,
        cond: out.cond,
        residual: out.residual,
        m_rank: out.m_rank,
        ..Telemetry::default()
    };
    for j in 0..N {
        tel.q_ref[j] = out.q_ref[j];
        tel.qd_ref[j] = out.qd_ref[j];
        tel.qdd_ref[j] = out.qdd_ref[j];
        tel.e[j] = out.e[j];
        tel.tau[j] = out.tau[j];
        tel.n_bar[j] = out.n_bar[j];
        for l in 0..N {
            tel.m_bar[j * MAX_JOINTS + l] = out.m_bar[(j, l)];
        }
    }
    tel
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{SMatrix, SVector};

    #[test]
    fn a_sample_round_trips_and_another_joint_count_is_refused() {
        let mut s = Sample {
            k: 41,
            n: 2,
            ..Sample::default()
        };
        s.q[..2].copy_from_slice(&[0.5, -1.25]);
        s.qd[..2].copy_from_slice(&[2.0, 3.0]);
        s.tau[..2].copy_from_slice(&[-4.0, 5.5]);
        // The padding beyond N must not leak in.
        s.q[2] = 99.0;
        let o = observation::<2>(&s).unwrap();
        assert_eq!(
            (o.k, o.q, o.qd, o.tau),
            (41, [0.5, -1.25], [2.0, 3.0], [-4.0, 5.5])
        );
        s.n = 7;
        assert_eq!(
            observation::<2>(&s),
            Err(WireError::JointCount {
                expected: 2,
                got: 7
            })
        );
    }

    #[test]
    fn command_and_telemetry_carry_every_field_of_the_output() {
        let out = Output {
            k: 9,
            tau: [1.5, -2.5],
            flags: protocol::flags::STEP_CLIPPED,
            lost: 3,
            after_gap: 2,
            q_ref: [0.1, 0.2],
            qd_ref: [0.3, 0.4],
            qdd_ref: [0.5, 0.6],
            e: [0.7, 0.8],
            m_bar: SMatrix::<f64, 2, 2>::new(4.0, 0.5, 0.5, 0.25),
            n_bar: SVector::<f64, 2>::new(-1.0, 1.0),
            cond: 123.0,
            residual: 0.01,
            m_rank: 1,
        };
        let t = CycleTimes {
            t_k_ns: 1000,
            recv_ns: 1100,
            compute_ns: 1150,
            send_ns: 1160,
            interarrival_ns: 999,
            estimate_ns: 30,
        };
        let c = command(&out, &t);
        assert_eq!(
            (c.k, c.n, c.tau[0], c.tau[1], c.tau[2]),
            (9, 2, 1.5, -2.5, 0.0)
        );
        assert_eq!((c.recv_ns, c.compute_ns, c.send_ns), (1100, 1150, 1160));
        let tel = telemetry(&out, &t);
        assert_eq!(tel.cycle_ns, 60, "send − receive = 1160 − 1100");
        assert_eq!((tel.lost, tel.flags, tel.cond), (3, out.flags, 123.0));
        assert_eq!((tel.residual, tel.m_rank, tel.reserved), (0.01, 1, 0));
        // Row-major with stride MAX_JOINTS: M̄12 at [1], M̄21 at [MAX_JOINTS].
        assert_eq!(
            [
                tel.m_bar[0],
                tel.m_bar[1],
                tel.m_bar[MAX_JOINTS],
                tel.m_bar[MAX_JOINTS + 1]
            ],
            [4.0, 0.5, 0.5, 0.25]
        );
        assert_eq!((tel.n_bar[0], tel.e[1], tel.qdd_ref[0]), (-1.0, 0.8, 0.5));
    }
}
