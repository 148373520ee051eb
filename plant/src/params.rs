//! Parameter requests to a running plant, decided here and nowhere else: a get, an all-or-none
//! set, or the outcome of an earlier request by its id.
//!
//! [`ParamDesk::decide`] turns a request into an immediate answer or a validated change for the
//! 1 ms loop; [`ParamDesk::applied`] records the loop's acknowledgement (the epoch and the k
//! from which the change holds) and builds the answer. Every outcome is remembered by request id
//! (the last [`REMEMBERED`]), so a request repeated by a client that timed out is answered with
//! its first outcome and never applied twice, and an outcome query tells the truth.
//! Runs in the plant's parameter thread: it allocates (names, reasons), the loop never does.

use crate::sim::ParamSet;
use dynamics::Manipulator;
use protocol::{read_str, write_str, ParamOp, ParamRequest, ParamResponse, MAX_PARAMS};

/// Outcomes kept for outcome queries and repeated requests.
pub const REMEMBERED: usize = 256;

/// What to do with a request.
#[derive(Debug, Clone, PartialEq)]
#[allow(clippy::large_enum_variant)] // one per request, on the parameter thread
pub enum Decision<M, const N: usize> {
    /// Answer now.
    Reply(ParamResponse),
    /// Hand this validated set to the loop, then call [`ParamDesk::applied`].
    Apply(ParamSet<M, N>),
}

/// The plant's parameter desk: the current parameters and the remembered outcomes.
#[derive(Debug, Clone)]
pub struct ParamDesk<M, const N: usize> {
    current: ParamSet<M, N>,
    epoch: u64,
    outcomes: std::collections::VecDeque<ParamResponse>,
    /// The request being applied (id, names).
    pending: Option<(u64, Vec<String>)>,
}

impl<M: Manipulator<N>, const N: usize> ParamDesk<M, N> {
    pub fn new(current: ParamSet<M, N>) -> Self {
        Self {
            current,
            epoch: 0,
            outcomes: std::collections::VecDeque::with_capacity(REMEMBERED),
            pending: None,
        }
    }

    pub fn current(&self) -> &ParamSet<M, N> {
        &self.current
    }

    fn remembered(&self, id: u64) -> Option<&ParamResponse> {
        self.outcomes.iter().rev().find(|r| r.id == id)
    }

    fn remember(&mut self, r: ParamResponse) {
        if self.outcomes.len() == REMEMBERED {
            self.outcomes.pop_front();
        }
        self.outcomes.push_back(r);
    }

    /// Decides `req` at the loop's current sample `k_now`.
    pub fn decide(&mut self, req: &ParamRequest, k_now: u64) -> Decision<M, N> {
        let mut resp = ParamResponse {
            id: req.id,
            epoch: self.epoch,
            effective_k: k_now,
            ..ParamResponse::default()
        };
        let n = (req.count as usize).min(MAX_PARAMS);
        let names: Vec<String> = (0..n)
            .map(|i| read_str(&req.names[i]).to_string())
            .collect();
        match req.op {
            ParamOp::Outcome => match self.remembered(req.id) {
                Some(r) => Decision::Reply(*r),
                None => {
                    resp.known = 0;
                    write_str(
                        &mut resp.reason,
                        "no request with this id reached the plant",
                    );
                    Decision::Reply(resp)
                }
            },
            ParamOp::Get => {
                let list = if names.is_empty() {
                    self.current.names()
                } else {
                    names
                };
                let mut unknown = Vec::new();
                for (i, name) in list.iter().take(MAX_PARAMS).enumerate() {
                    write_str(&mut resp.names[i], name);
                    resp.values[i] = self.current.get(name).unwrap_or_else(|| {
                        unknown.push(name.clone());
                        f64::NAN
                    });
                }
                resp.count = list.len().min(MAX_PARAMS) as u32;
                resp.accepted = unknown.is_empty() as u32;
                if !unknown.is_empty() {
                    let msg = format!(
                        "unknown parameter(s) {}; known: {}",
                        unknown.join(", "),
                        self.current.names().join(", ")
                    );
                    write_str(&mut resp.reason, &msg);
                }
                Decision::Reply(resp)
            }
            ParamOp::Set => {
                if let Some(r) = self.remembered(req.id) {
                    return Decision::Reply(*r);
                }
                let pairs: Vec<(&str, f64)> = names
                    .iter()
                    .map(String::as_str)
                    .zip(req.values[..n].iter().copied())
                    .collect();
                match self.current.with(&pairs) {
                    Err(e) => {
                        write_str(&mut resp.reason, &e.to_string());
                        self.remember(resp);
                        Decision::Reply(resp)
                    }
                    Ok(new) => {
                        self.pending = Some((req.id, names));
                        Decision::Apply(new)
                    }
                }
            }
        }
    }

    /// The loop installed `new` from sample `k` on, as parameter epoch `epoch`.
    pub fn applied(&mut self, new: ParamSet<M, N>, epoch: u64, k: u64) -> ParamResponse {
        let (id, names) = self.pending.take().unwrap_or_default();
        self.current = new;
        self.epoch = epoch;
        let mut resp = ParamResponse {
            id,
            accepted: 1,
            epoch,
            effective_k: k,
            count: names.len() as u32,
            ..ParamResponse::default()
        };
        for (i, name) in names.iter().enumerate() {
            write_str(&mut resp.names[i], name);
            resp.values[i] = self.current.get(name).unwrap_or(f64::NAN);
        }
        self.remember(resp);
        resp
    }

    /// The loop stopped before it took the pending change: it was not applied.
    pub fn not_applied(&mut self, why: &str) -> ParamResponse {
        let (id, _) = self.pending.take().unwrap_or_default();
        let mut resp = ParamResponse {
            id,
            epoch: self.epoch,
            ..ParamResponse::default()
        };
        write_str(&mut resp.reason, why);
        self.remember(resp);
        resp
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::setup::PlantSetup;
    use scenario::Trajectory;

    fn desk() -> ParamDesk<dynamics::Arm<2>, 2> {
        let traj = Trajectory::new(&Default::default()).unwrap();
        let setup = PlantSetup::planar2(&Default::default(), &traj, 1.0, 1).unwrap();
        ParamDesk::new(setup.params)
    }

    fn req(op: ParamOp, id: u64, pairs: &[(&str, f64)]) -> ParamRequest {
        let mut r = ParamRequest {
            op,
            id,
            count: pairs.len() as u32,
            ..ParamRequest::default()
        };
        for (i, (n, v)) in pairs.iter().enumerate() {
            write_str(&mut r.names[i], n);
            r.values[i] = *v;
        }
        r
    }

    #[test]
    fn a_set_is_applied_once_and_its_outcome_is_remembered_by_id() {
        let mut d = desk();
        let Decision::Apply(new) = d.decide(&req(ParamOp::Set, 7, &[("ZZ1R", 8.0)]), 100) else {
            panic!("a valid set goes to the loop");
        };
        let r = d.applied(new, 1, 102);
        assert_eq!((r.id, r.accepted, r.epoch, r.effective_k), (7, 1, 1, 102));
        assert_eq!(d.current().get("ZZ1R"), Some(8.0));
        // The same id again (a client that timed out and retried) is not applied again.
        match d.decide(&req(ParamOp::Set, 7, &[("ZZ1R", 8.0)]), 500) {
            Decision::Reply(again) => assert_eq!(again, r),
            Decision::Apply(_) => panic!("applied twice"),
        }
        // Asking for the outcome gives the same answer; an id never sent is unknown.
        assert_eq!(
            d.decide(&req(ParamOp::Outcome, 7, &[]), 600),
            Decision::Reply(r)
        );
        let Decision::Reply(u) = d.decide(&req(ParamOp::Outcome, 8, &[]), 600) else {
            panic!()
        };
        assert_eq!((u.known, u.accepted), (0, 0));
    }

    #[test]
    fn a_bad_set_is_rejected_whole_and_remembered() {
        let mut d = desk();
        let Decision::Reply(r) = d.decide(
            &req(ParamOp::Set, 3, &[("FV1", 0.5), ("ZZ1R", f64::NAN)]),
            10,
        ) else {
            panic!("NaN must be rejected");
        };
        assert_eq!(r.accepted, 0);
        assert!(read_str(&r.reason).contains("not a finite number"));
        assert_eq!(
            d.current().get("FV1"),
            Some(0.3),
            "all or nothing: FV1 unchanged"
        );
        assert_eq!(
            d.decide(&req(ParamOp::Outcome, 3, &[]), 11),
            Decision::Reply(r)
        );
    }

    #[test]
    fn a_change_the_loop_never_took_is_reported_not_applied() {
        let mut d = desk();
        let Decision::Apply(_) = d.decide(&req(ParamOp::Set, 5, &[("ZZ1R", 6.0)]), 0) else {
            panic!()
        };
        let r = d.not_applied("the plant loop has stopped");
        assert_eq!((r.id, r.accepted), (5, 0));
        assert_eq!(d.current().get("ZZ1R"), Some(3.9));
    }

    #[test]
    fn the_last_remembered_outcomes_are_kept_and_older_ones_forgotten() {
        // REMEMBERED + 1 rejected sets (ids 1..): the first is forgotten, the second is the
        // oldest still known, and a repeat of it is answered, not decided again.
        let mut d = desk();
        for id in 1..=REMEMBERED as u64 + 1 {
            let Decision::Reply(r) = d.decide(&req(ParamOp::Set, id, &[("FV1", -1.0)]), id) else {
                panic!("a negative friction must be rejected");
            };
            assert_eq!((r.id, r.accepted), (id, 0));
        }
        let outcome =
            |d: &mut ParamDesk<_, 2>, id| match d.decide(&req(ParamOp::Outcome, id, &[]), 9999) {
                Decision::Reply(r) => r,
                Decision::Apply(_) => panic!(),
            };
        assert_eq!(outcome(&mut d, 1).known, 0, "the oldest is forgotten");
        let second = outcome(&mut d, 2);
        assert_eq!((second.known, second.id, second.effective_k), (1, 2, 2));
        let last = outcome(&mut d, REMEMBERED as u64 + 1);
        assert_eq!((last.known, last.accepted), (1, 0));
        // A repeated set of a remembered id gets its first outcome, even if it is valid now.
        let Decision::Reply(again) = d.decide(&req(ParamOp::Set, 2, &[("FV1", 0.4)]), 10_000)
        else {
            panic!("a remembered id must not be applied");
        };
        assert_eq!((again.accepted, again.effective_k), (0, 2));
    }

    #[test]
    fn a_get_names_unknown_parameters() {
        let mut d = desk();
        let Decision::Reply(r) =
            d.decide(&req(ParamOp::Get, 1, &[("ZZ1R", 0.0), ("BOGUS", 0.0)]), 0)
        else {
            panic!()
        };
        assert_eq!((r.accepted, r.count, r.values[0]), (0, 2, 3.9));
        assert!(r.values[1].is_nan() && read_str(&r.reason).contains("BOGUS"));
    }
}
