//! Settings requests to a running controller, decided here and nowhere else: a get, an
//! all-or-none set of `[controller]` keys, or the outcome of an earlier request by its id (the
//! same exchange as the plant's parameters, [`protocol::SettingsRequest`]).
//!
//! [`SettingsDesk::decide`] turns a request into an immediate answer or the controllers to
//! switch to, built and validated here (which allocates: the desk runs on the controller's
//! settings thread, never in its cycle); [`SettingsDesk::applied`] records the k from which the
//! cycle holds them. Every outcome is remembered by request id (the last [`REMEMBERED`]), so a
//! request repeated by a client that timed out is answered with its first outcome and never
//! applied twice.

use crate::config::ControllerConfig;
use crate::cycle::Controller;
use protocol::{read_str, write_str, ParamOp, SettingsRequest, SettingsResponse};
use std::collections::VecDeque;

/// Outcomes kept for outcome queries and repeated requests.
pub const REMEMBERED: usize = 64;

/// The controllers a set switches to: the one for the running plant and a fresh one for a next.
#[derive(Debug, Clone)]
pub struct Switch<const N: usize> {
    pub next: Controller<N>,
    pub fresh: Controller<N>,
}

impl<const N: usize> Switch<N> {
    /// The controllers for `cfg`, built as `proto` was (trajectory, period, model) and
    /// validated as a whole. Allocates: never in the cycle.
    pub fn to(
        proto: &Controller<N>,
        cfg: &ControllerConfig,
    ) -> Result<Self, crate::cycle::ControllerError> {
        let next = proto.reconfigured(cfg)?;
        Ok(Self {
            fresh: next.clone(),
            next,
        })
    }
}

/// What to do with a request.
#[derive(Debug)]
#[allow(clippy::large_enum_variant)] // one per request, on the settings thread
pub enum Decision<const N: usize> {
    /// Answer now.
    Reply(Box<SettingsResponse>),
    /// Hand this to the cycle, then call [`SettingsDesk::applied`] with the k it holds from.
    Apply(Box<Switch<N>>),
}

/// The settings text of a config (TOML).
pub fn text(cfg: &ControllerConfig) -> String {
    toml::to_string(&cfg.to_table()).unwrap_or_default()
}

/// Parses `KEY=VALUE` assignments (a value that is not TOML is a string: `scheme=tdc`) into
/// the TOML text of a set.
pub fn assignments(args: &[String]) -> Result<String, String> {
    let mut out = String::new();
    for a in args {
        let (k, v) = a
            .split_once('=')
            .ok_or_else(|| format!("{a:?}: expected KEY=VALUE"))?;
        let k = k.trim();
        let ok = !k.is_empty()
            && k.split('.').all(|p| {
                !p.is_empty()
                    && p.bytes()
                        .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
            });
        if !ok {
            return Err(format!(
                "{k:?}: a key is names of A-Z a-z 0-9 _ - joined by '.' (gains.pole)"
            ));
        }
        let v = v.trim();
        let value = if toml::from_str::<toml::Table>(&format!("x = {v}")).is_ok() {
            v.to_string()
        } else {
            toml::Value::String(v.to_string()).to_string()
        };
        out.push_str(&format!("{k} = {value}\n"));
    }
    // the whole set must be one valid table (a key given twice is refused here)
    toml::from_str::<toml::Table>(&out).map_err(|e| e.to_string().replace('\n', " "))?;
    Ok(out)
}

/// The controller's settings desk: the settings in force and the remembered outcomes.
#[derive(Debug)]
pub struct SettingsDesk<const N: usize> {
    /// Built as the running controller was (trajectory, period, model).
    proto: Controller<N>,
    current: ControllerConfig,
    outcomes: VecDeque<SettingsResponse>,
    pending: Option<(u64, ControllerConfig)>,
}

impl<const N: usize> SettingsDesk<N> {
    pub fn new(proto: Controller<N>) -> Self {
        Self {
            current: proto.settings().clone(),
            proto,
            outcomes: VecDeque::with_capacity(REMEMBERED),
            pending: None,
        }
    }

    pub fn current(&self) -> &ControllerConfig {
        &self.current
    }

    fn remembered(&self, id: u64) -> Option<&SettingsResponse> {
        self.outcomes.iter().rev().find(|r| r.id == id)
    }

    fn remember(&mut self, r: &SettingsResponse) {
        if self.outcomes.len() == REMEMBERED {
            self.outcomes.pop_front();
        }
        self.outcomes.push_back(*r);
    }

    fn answer(&self, id: u64, k: u64) -> Box<SettingsResponse> {
        let mut r = Box::new(SettingsResponse {
            id,
            effective_k: k,
            ..SettingsResponse::default()
        });
        write_str(&mut r.text, &text(&self.current));
        r
    }

    /// Decides `req`; `k_next` is the k of the next sample the cycle will observe.
    pub fn decide(&mut self, req: &SettingsRequest, k_next: u64) -> Decision<N> {
        match req.op {
            ParamOp::Outcome => match self.remembered(req.id) {
                Some(r) => Decision::Reply(Box::new(*r)),
                None => {
                    let mut r = self.answer(req.id, k_next);
                    r.known = 0;
                    write_str(
                        &mut r.reason,
                        "no request with this id reached the controller",
                    );
                    Decision::Reply(r)
                }
            },
            ParamOp::Get => {
                let mut r = self.answer(req.id, k_next);
                r.accepted = 1;
                Decision::Reply(r)
            }
            ParamOp::Set => {
                if let Some(r) = self.remembered(req.id) {
                    return Decision::Reply(Box::new(*r));
                }
                match self.validate(read_str(&req.text)) {
                    Err(why) => {
                        let mut r = self.answer(req.id, k_next);
                        write_str(&mut r.reason, &why);
                        self.remember(&r);
                        Decision::Reply(r)
                    }
                    Ok((cfg, switch)) => {
                        self.pending = Some((req.id, cfg));
                        Decision::Apply(switch)
                    }
                }
            }
        }
    }

    /// The settings `text` would give, and the controllers for them.
    fn validate(&self, text: &str) -> Result<(ControllerConfig, Box<Switch<N>>), String> {
        let overlay: toml::Table = toml::from_str(text)
            .map_err(|e| format!("not TOML: {}", e.to_string().replace('\n', " ")))?;
        if overlay.is_empty() {
            return Err("no setting given".into());
        }
        let cfg = self.current.overlaid(&overlay)?;
        let switch = Switch::to(&self.proto, &cfg).map_err(|e| e.to_string())?;
        Ok((cfg, Box::new(switch)))
    }

    /// The cycle holds the pending settings from sample `k` on.
    pub fn applied(&mut self, k: u64) -> SettingsResponse {
        let (id, cfg) = self.pending.take().unwrap_or_default();
        self.current = cfg;
        let mut r = self.answer(id, k);
        r.accepted = 1;
        self.remember(&r);
        *r
    }

    /// The cycle stopped before it took the pending settings: they were not applied.
    pub fn not_applied(&mut self, why: &str, k: u64) -> SettingsResponse {
        let (id, _) = self.pending.take().unwrap_or_default();
        let mut r = self.answer(id, k);
        write_str(&mut r.reason, why);
        self.remember(&r);
        *r
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Scheme;
    use scenario::trajectory::{Trajectory, TrajectoryConfig};

    fn desk() -> SettingsDesk<2> {
        let traj = Trajectory::new(&TrajectoryConfig::default()).unwrap();
        let c = Controller::new(&ControllerConfig::default(), &traj, 1e-3, None).unwrap();
        SettingsDesk::new(c)
    }

    fn req(op: ParamOp, id: u64, text: &str) -> SettingsRequest {
        let mut r = SettingsRequest {
            op,
            id,
            ..SettingsRequest::default()
        };
        write_str(&mut r.text, text);
        r
    }

    #[test]
    fn a_set_is_applied_once_and_its_outcome_is_remembered() {
        let mut d = desk();
        let Decision::Apply(sw) = d.decide(&req(ParamOp::Set, 7, "scheme = \"tdc\""), 100) else {
            panic!("not applied")
        };
        assert_eq!(sw.next.scheme(), Scheme::Tdc);
        let r = d.applied(100);
        assert_eq!((r.accepted, r.effective_k, r.id), (1, 100, 7));
        assert!(read_str(&r.text).contains("scheme = \"tdc\""));
        assert_eq!(d.current().kind(), Scheme::Tdc);
        // the same id again: its first outcome, nothing applied again
        let Decision::Reply(again) = d.decide(&req(ParamOp::Set, 7, "scheme = \"pid\""), 200)
        else {
            panic!("applied twice")
        };
        assert_eq!((again.accepted, again.effective_k), (1, 100));
        let Decision::Reply(o) = d.decide(&req(ParamOp::Outcome, 7, ""), 300) else {
            panic!()
        };
        assert_eq!((o.known, o.accepted, o.effective_k), (1, 1, 100));
        let Decision::Reply(o) = d.decide(&req(ParamOp::Outcome, 8, ""), 300) else {
            panic!()
        };
        assert_eq!((o.known, o.accepted), (0, 0));
    }

    #[test]
    fn a_bad_set_is_refused_with_a_reason_and_changes_nothing() {
        let mut d = desk();
        for (i, (text, why)) in [
            ("window_s = -1", "window_s"),
            (
                "scheme = \"tdc\"\nwindow_s = 0.1",
                "unknown field `window_s`",
            ),
            ("gains.pole = nan", "gains"),
            ("nope = 1", "unknown field `nope`"),
            ("scheme = \"computed-torque\"", "nominal model"),
            ("", "no setting"),
            ("window_s = ", "not TOML"),
        ]
        .into_iter()
        .enumerate()
        {
            let Decision::Reply(r) = d.decide(&req(ParamOp::Set, 1 + i as u64, text), 5) else {
                panic!("{text:?} accepted")
            };
            assert_eq!(r.accepted, 0, "{text}");
            assert!(
                read_str(&r.reason).contains(why),
                "{text}: {}",
                read_str(&r.reason)
            );
            assert_eq!(d.current(), &ControllerConfig::default());
        }
    }

    #[test]
    fn the_last_remembered_outcomes_are_kept_and_older_ones_forgotten() {
        let mut d = desk();
        for id in 1..=REMEMBERED as u64 + 1 {
            let Decision::Reply(r) = d.decide(&req(ParamOp::Set, id, "window_s = -1"), id) else {
                panic!("a negative window must be refused")
            };
            assert_eq!((r.id, r.accepted), (id, 0));
        }
        let outcome =
            |d: &mut SettingsDesk<2>, id| match d.decide(&req(ParamOp::Outcome, id, ""), 9999) {
                Decision::Reply(r) => r,
                Decision::Apply(_) => panic!(),
            };
        assert_eq!(outcome(&mut d, 1).known, 0, "the oldest is forgotten");
        let second = outcome(&mut d, 2);
        assert_eq!((second.known, second.id, second.effective_k), (1, 2, 2));
        assert_eq!(outcome(&mut d, REMEMBERED as u64 + 1).known, 1);
        // A repeat of a remembered id gets its first outcome, even if it is valid now.
        let Decision::Reply(again) = d.decide(&req(ParamOp::Set, 2, "window_s = 0.1"), 10_000)
        else {
            panic!("a remembered id must not be applied")
        };
        assert_eq!((again.accepted, again.effective_k), (0, 2));
    }

    #[test]
    fn assignments_quote_words_and_refuse_bad_keys() {
        let t = assignments(&["scheme=tdc".into(), "gains.pole=30".into()]).unwrap();
        assert_eq!(t, "scheme = \"tdc\"\ngains.pole = 30\n");
        assert!(assignments(&["pole".into()]).is_err());
        assert!(assignments(&["a b=1".into()]).is_err());
        assert!(assignments(&["x=1".into(), "x=2".into()]).is_err());
        let t = assignments(&["initial_m=[1, 2]".into()]).unwrap();
        assert_eq!(t, "initial_m = [1, 2]\n");
    }
}
