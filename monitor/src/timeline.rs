//! The scenario's timeline as the launcher applies it to a live plant: entry i (a parameter
//! set at time t, due at cycle k_i = ⌈t / Ts⌉) is sent through the plant's parameter service
//! once the plant is close enough to k_i, and its outcome is described for the report.
//!
//! The launcher sees the plant's k about 5 ms late (it polls its subscribers every 5 ms) and the
//! plant's parameter thread looks every 2 ms, so an entry is sent [`LEAD_CYCLES`] cycles ahead:
//! the change then holds near t, at the k the plant acknowledges (which the report shows).

use protocol::{read_str, ParamResponse};
use scenario::TimelineEntry;

/// How many cycles before its k an entry is sent.
pub const LEAD_CYCLES: u64 = 4;

/// Whether entry due at `k_target` is to be sent now, the plant being at `k_now`.
pub fn due(k_now: u64, k_target: u64) -> bool {
    k_now + LEAD_CYCLES >= k_target
}

/// What became of a request, as the client knows it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Sent<'a> {
    Answered(&'a ParamResponse),
    Unreachable,
    NotDelivered,
}

/// The report's line for an entry.
pub fn describe(e: &TimelineEntry, outcome: Sent<'_>, error: &str) -> String {
    let head = format!("t = {:.3} s: {:?}", e.t, e.set);
    match outcome {
        Sent::Answered(r) if r.accepted == 1 => {
            format!("{head} accepted, holds from k = {}", r.effective_k)
        }
        Sent::Answered(r) => format!("{head} REJECTED: {}", read_str(&r.reason)),
        Sent::Unreachable => format!("{head} unknown: plant unreachable"),
        Sent::NotDelivered => format!("{head} not delivered: {error}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::write_str;

    #[test]
    fn an_entry_is_sent_four_cycles_ahead() {
        // Due at k = 2000: not at 1995, from 1996 on (1996 + 4 = 2000), also when late.
        assert!(!due(1995, 2000));
        assert!(due(1996, 2000));
        assert!(due(2500, 2000));
        assert!(due(0, 3), "an entry in the first cycles is sent at once");
    }

    #[test]
    fn outcomes_are_described_as_the_plant_gave_them() {
        let e = TimelineEntry {
            t: 2.0,
            set: [("ZZ1R".to_string(), 8.0)].into_iter().collect(),
        };
        let ok = ParamResponse {
            accepted: 1,
            effective_k: 2001,
            ..ParamResponse::default()
        };
        assert_eq!(
            describe(&e, Sent::Answered(&ok), ""),
            "t = 2.000 s: {\"ZZ1R\": 8.0} accepted, holds from k = 2001"
        );
        let mut no = ParamResponse::default();
        write_str(&mut no.reason, "ZZ1R = -1: inertia");
        assert!(describe(&e, Sent::Answered(&no), "").ends_with("REJECTED: ZZ1R = -1: inertia"));
        assert!(describe(&e, Sent::Unreachable, "").ends_with("unknown: plant unreachable"));
        assert!(describe(&e, Sent::NotDelivered, "gone").ends_with("not delivered: gone"));
    }
}
