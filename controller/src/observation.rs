//! One sample as the controller sees it: the measured q, q̇ and the torque of [t_{k−1}, t_k) at
//! sample k. Its own module because every layer takes it (the cycle, each scheme, the session,
//! the wire): none of them has to import another to name it.

/// One sample as the controller sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation<const N: usize> {
    pub k: u64,
    pub q: [f64; N],
    pub qd: [f64; N],
    pub tau: [f64; N],
}
