//! How a member of the loop judges a peer it hears from, the same in the controller (about the
//! plant) and the monitor (about both): pure rules, times in, verdicts out.
//!
//! - A stream is asked about only after [`SILENCE_NS`] of silence, and at most once per
//!   [`SILENCE_NS`] ([`Silence::due`]): listing a domain's nodes is file-system work.
//! - After a silence, the peer's node says the rest ([`NodeState`], read by the transport): a
//!   live node is a stalled or stopped process; a dead node (its lock free) a death; an absent
//!   node an exit, which is a death unless the peer ended its run first ([`died`]), because a
//!   dead node may already have been cleaned up by another process.
//! - A peer whose node the domain never showed (a loop on another host, seen through a tunnel's
//!   mirror) can only be judged by its streams: after [`REMOTE_SILENCE_NS`].

use crate::PERIOD_NS;

/// How long a stream may be silent before its publisher's node is looked at.
pub const SILENCE_NS: u64 = 100 * PERIOD_NS;
/// Silence after which a peer whose node this domain never showed is taken as gone.
pub const REMOTE_SILENCE_NS: u64 = 2000 * PERIOD_NS;

/// What the domain knows of a peer process, by its node's name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NodeState {
    /// A node of that name holds its lock: the process lives (it may be stopped or slow).
    Alive,
    /// A node of that name exists but its lock is free: the process died without cleaning up
    /// (SIGKILL, crash).
    Dead,
    /// No node of that name: never started, or exited cleanly.
    Absent,
}

/// Whether a peer silent with its node in `state` died; `ended`: its last message carried the
/// end of its run. A dead node is a death even after the end (it crashed while ending).
pub fn died(state: NodeState, ended: bool) -> bool {
    match state {
        NodeState::Alive => false,
        NodeState::Dead => true,
        NodeState::Absent => !ended,
    }
}

/// One stream's silence.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Silence {
    /// Whether anything was heard yet.
    pub seen: bool,
    last_ns: u64,
    last_check_ns: u64,
}

impl Silence {
    pub fn new(now_ns: u64) -> Self {
        Self {
            seen: false,
            last_ns: now_ns,
            last_check_ns: now_ns,
        }
    }

    /// A message arrived at `now_ns`.
    pub fn heard(&mut self, now_ns: u64) {
        self.seen = true;
        self.last_ns = now_ns;
    }

    /// How long the stream has been silent (since the start, before its first message).
    pub fn silent_ns(&self, now_ns: u64) -> u64 {
        now_ns.saturating_sub(self.last_ns)
    }

    /// Whether the peer's node should be looked at now: silent for [`SILENCE_NS`], and not
    /// asked within the last [`SILENCE_NS`] (marks it asked).
    pub fn due(&mut self, now_ns: u64) -> bool {
        let due = self.silent_ns(now_ns) >= SILENCE_NS
            && now_ns.saturating_sub(self.last_check_ns) >= SILENCE_NS;
        if due {
            self.last_check_ns = now_ns;
        }
        due
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn a_silence_is_asked_about_only_after_100_ms_and_then_at_most_every_100_ms() {
        let mut s = Silence::new(0);
        s.heard(10 * MS);
        assert!(!s.due(109 * MS));
        assert!(s.due(110 * MS));
        assert!(!s.due(150 * MS), "asked again within 100 ms");
        assert!(s.due(210 * MS));
        s.heard(211 * MS);
        assert!(!s.due(300 * MS));
        assert_eq!(s.silent_ns(300 * MS), 89 * MS);
    }

    #[test]
    fn a_death_is_a_dead_node_or_an_absent_one_before_the_end() {
        use NodeState::*;
        assert!(!died(Alive, false) && !died(Alive, true));
        assert!(died(Dead, false) && died(Dead, true));
        assert!(died(Absent, false) && !died(Absent, true));
    }
}
