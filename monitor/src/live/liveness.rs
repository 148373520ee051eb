//! What an attached monitor concludes about its peers from their streams and, after a silence,
//! from their nodes: pure decisions (times in, verdicts out), unit-tested here; the attach loop
//! feeds it the arrival times and, when asked, the peers' node states.
//!
//! The rules:
//! - A stream is asked about only after [`SILENCE_NS`] of silence, and at most once per
//!   [`SILENCE_NS`] (listing a domain's nodes is file-system work).
//! - A plant whose node is absent after its END_OF_RUN cycle ended its run; absent without it,
//!   or dead, it died ([`protocol::liveness::died`], the controller's rule too).
//! - A peer whose node this domain never showed (a loop on another host, seen through a
//!   tunnel's mirror) is judged by its streams alone, after [`REMOTE_SILENCE_NS`].
//! - The controller going is said once; the run goes on (the plant applies the safe torque).

pub use protocol::liveness::{NodeState, REMOTE_SILENCE_NS, SILENCE_NS};

/// A peer of the loop, by its node name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Peer {
    Plant,
    Controller,
}

impl Peer {
    pub fn node_name(self) -> &'static str {
        match self {
            Peer::Plant => "plant",
            Peer::Controller => "controller",
        }
    }
}

/// What the monitor concludes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Verdict {
    /// Nothing new.
    Quiet,
    /// The plant ended its run: the attach ends (a success).
    PlantEnded,
    /// The plant died: the attach ends and fails, saying how.
    PlantDied(&'static str),
    /// The controller is gone (said once; the run goes on).
    ControllerGone(&'static str),
}

#[derive(Debug, Clone, Default)]
struct Stream {
    seen: bool,
    last_ns: u64,
    /// Whether its node was ever seen alive in this domain.
    node_seen: bool,
    /// Whether the node was looked at on the first message.
    checked: bool,
}

/// The monitor's view of its peers.
#[derive(Debug, Clone)]
pub struct Liveness {
    plant: Stream,
    controller: Stream,
    plant_ended: bool,
    controller_said: bool,
    last_check_ns: u64,
    start_ns: u64,
}

impl Liveness {
    pub fn new(now_ns: u64) -> Self {
        let s = Stream {
            last_ns: now_ns,
            ..Stream::default()
        };
        Self {
            plant: s.clone(),
            controller: s,
            plant_ended: false,
            controller_said: false,
            last_check_ns: now_ns,
            start_ns: now_ns,
        }
    }

    /// A truth message arrived; `end_of_run` when it carries END_OF_RUN.
    pub fn truth(&mut self, now_ns: u64, end_of_run: bool) {
        self.plant.seen = true;
        self.plant.last_ns = now_ns;
        self.plant_ended |= end_of_run;
    }

    /// A telemetry message arrived (the controller speaks again if it had gone).
    pub fn telemetry(&mut self, now_ns: u64) {
        self.controller.seen = true;
        self.controller.last_ns = now_ns;
        self.controller_said = false;
    }

    pub fn seen_plant(&self) -> bool {
        self.plant.seen
    }

    /// The peer whose node should be looked at once, at its first message (that decides
    /// whether its silence is judged by its node or by its streams alone); give the answer to
    /// [`Liveness::first_look`].
    pub fn first_look_due(&self) -> Option<Peer> {
        if self.plant.seen && !self.plant.checked {
            Some(Peer::Plant)
        } else if self.controller.seen && !self.controller.checked {
            Some(Peer::Controller)
        } else {
            None
        }
    }

    pub fn first_look(&mut self, peer: Peer, state: NodeState) {
        let s = self.stream(peer);
        s.checked = true;
        s.node_seen |= state == NodeState::Alive;
    }

    /// The peer whose node should be asked about now, after a silence (marks it asked).
    pub fn check_due(&mut self, now_ns: u64) -> Option<Peer> {
        if now_ns.saturating_sub(self.last_check_ns) < SILENCE_NS {
            return None;
        }
        let silent = |s: &Stream| s.seen && now_ns.saturating_sub(s.last_ns) >= SILENCE_NS;
        let peer = if silent(&self.plant) {
            Peer::Plant
        } else if silent(&self.controller) && !self.controller_said {
            Peer::Controller
        } else {
            return None;
        };
        self.last_check_ns = now_ns;
        Some(peer)
    }

    /// The verdict on `peer`'s silence, given its node's state.
    pub fn judge(&mut self, now_ns: u64, peer: Peer, state: NodeState) -> Verdict {
        let ended = self.plant_ended;
        let s = self.stream(peer);
        if state == NodeState::Alive {
            s.node_seen = true;
            return Verdict::Quiet;
        }
        let silent = now_ns.saturating_sub(s.last_ns);
        if !s.node_seen && silent < REMOTE_SILENCE_NS && !(peer == Peer::Plant && ended) {
            return Verdict::Quiet;
        }
        match peer {
            Peer::Plant if !protocol::liveness::died(state, ended) => Verdict::PlantEnded,
            Peer::Plant => Verdict::PlantDied(if state == NodeState::Dead {
                "its node is dead (killed or crashed)"
            } else {
                "its streams stopped without the end of its run"
            }),
            Peer::Controller => {
                self.controller_said = true;
                Verdict::ControllerGone(if state == NodeState::Dead {
                    "its node is dead (killed or crashed)"
                } else {
                    "it exited"
                })
            }
        }
    }

    /// Whether no plant spoke within `wait_ns` of the start.
    pub fn no_plant_within(&self, now_ns: u64, wait_ns: u64) -> bool {
        !self.plant.seen && now_ns.saturating_sub(self.start_ns) > wait_ns
    }

    fn stream(&mut self, peer: Peer) -> &mut Stream {
        match peer {
            Peer::Plant => &mut self.plant,
            Peer::Controller => &mut self.controller,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn local(now: u64) -> Liveness {
        let mut l = Liveness::new(now);
        l.truth(now, false);
        l.telemetry(now);
        assert_eq!(l.first_look_due(), Some(Peer::Plant));
        l.first_look(Peer::Plant, NodeState::Alive);
        assert_eq!(l.first_look_due(), Some(Peer::Controller));
        l.first_look(Peer::Controller, NodeState::Alive);
        assert_eq!(l.first_look_due(), None);
        l
    }

    #[test]
    fn nothing_is_asked_while_the_streams_flow_nor_twice_within_100_ms() {
        let mut l = local(0);
        for t in 1..=500 {
            l.truth(t * MS, false);
            l.telemetry(t * MS);
            assert_eq!(l.check_due(t * MS), None);
        }
        // The plant silent from 500 ms on.
        assert_eq!(l.check_due(599 * MS), None);
        assert_eq!(l.check_due(600 * MS), Some(Peer::Plant));
        assert_eq!(l.check_due(650 * MS), None);
        assert_eq!(l.check_due(700 * MS), Some(Peer::Plant));
    }

    #[test]
    fn a_plant_gone_after_its_last_cycle_ended_and_one_gone_without_it_died() {
        let mut l = local(0);
        l.truth(10 * MS, true);
        assert_eq!(l.check_due(110 * MS), Some(Peer::Plant));
        assert_eq!(
            l.judge(110 * MS, Peer::Plant, NodeState::Absent),
            Verdict::PlantEnded
        );
        // A dead node is a death even after the end (it crashed while ending), as the
        // controller judges it: the rule is protocol::liveness::died.
        assert!(matches!(
            l.judge(110 * MS, Peer::Plant, NodeState::Dead),
            Verdict::PlantDied(_)
        ));
        let mut l = local(0);
        assert_eq!(
            l.judge(110 * MS, Peer::Plant, NodeState::Absent),
            Verdict::PlantDied("its streams stopped without the end of its run")
        );
        assert_eq!(
            l.judge(110 * MS, Peer::Plant, NodeState::Dead),
            Verdict::PlantDied("its node is dead (killed or crashed)")
        );
        // Alive but silent (SIGSTOP): nothing to conclude.
        assert_eq!(
            l.judge(5000 * MS, Peer::Plant, NodeState::Alive),
            Verdict::Quiet
        );
    }

    #[test]
    fn a_remote_plant_is_judged_by_its_streams_after_two_seconds() {
        let mut l = Liveness::new(0);
        l.truth(0, false);
        l.first_look(Peer::Plant, NodeState::Absent);
        assert_eq!(
            l.judge(1999 * MS, Peer::Plant, NodeState::Absent),
            Verdict::Quiet
        );
        assert!(matches!(
            l.judge(2000 * MS, Peer::Plant, NodeState::Absent),
            Verdict::PlantDied(_)
        ));
        // Its END_OF_RUN cycle is seen through the tunnel: it ended, without waiting.
        let mut l = Liveness::new(0);
        l.truth(0, true);
        l.first_look(Peer::Plant, NodeState::Absent);
        assert_eq!(
            l.judge(100 * MS, Peer::Plant, NodeState::Absent),
            Verdict::PlantEnded
        );
    }

    #[test]
    fn the_controller_going_is_said_once_and_again_only_after_it_spoke_again() {
        let mut l = local(0);
        for t in 1..=300 {
            l.truth(t * MS, false);
        }
        assert_eq!(l.check_due(300 * MS), Some(Peer::Controller));
        assert_eq!(
            l.judge(300 * MS, Peer::Controller, NodeState::Dead),
            Verdict::ControllerGone("its node is dead (killed or crashed)")
        );
        l.truth(400 * MS, false);
        assert_eq!(l.check_due(400 * MS), None, "said once");
        // A new controller speaks, then exits.
        l.telemetry(500 * MS);
        l.truth(700 * MS, false);
        assert_eq!(l.check_due(700 * MS), Some(Peer::Controller));
        assert_eq!(
            l.judge(700 * MS, Peer::Controller, NodeState::Absent),
            Verdict::ControllerGone("it exited")
        );
    }

    #[test]
    fn a_remote_controller_is_gone_only_after_two_seconds_of_silence() {
        let mut l = Liveness::new(0);
        l.truth(0, false);
        l.telemetry(0);
        l.first_look(Peer::Plant, NodeState::Absent);
        l.first_look(Peer::Controller, NodeState::Absent);
        assert_eq!(
            l.judge(1500 * MS, Peer::Controller, NodeState::Absent),
            Verdict::Quiet
        );
        assert_eq!(
            l.judge(2000 * MS, Peer::Controller, NodeState::Absent),
            Verdict::ControllerGone("it exited")
        );
    }

    #[test]
    fn no_plant_is_reported_only_past_the_wait_and_only_if_none_spoke() {
        let mut l = Liveness::new(1000 * MS);
        assert!(!l.no_plant_within(5000 * MS, 10_000 * MS));
        assert!(l.no_plant_within(11_001 * MS, 10_000 * MS));
        l.truth(11_002 * MS, false);
        assert!(!l.no_plant_within(20_000 * MS, 10_000 * MS));
    }
}
