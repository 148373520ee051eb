//! The scenario's timeline as the launcher applies it to a live loop: entry i (a parameter set
//! and/or controller settings at time t, due at cycle k_i = ⌈t / Ts⌉) is sent through the
//! plant's parameter service and the controller's settings service once the plant is close
//! enough to k_i, and its outcome is described for the report.
//!
//! The launcher sees the plant's k about 5 ms late (it polls its subscribers every 5 ms) and the
//! plant's parameter thread looks every 2 ms, so an entry is sent [`LEAD_CYCLES`] cycles ahead:
//! the change then holds near t, at the k the plant acknowledges (which the report shows).

use protocol::{read_str, ParamResponse, SettingsResponse};
use scenario::TimelineEntry;

/// How many cycles before its k an entry is sent.
pub const LEAD_CYCLES: u64 = 4;

/// Whether entry due at `k_target` is to be sent now, the plant being at `k_now`.
pub fn due(k_now: u64, k_target: u64) -> bool {
    k_now + LEAD_CYCLES >= k_target
}

/// An answer of the plant or the controller.
pub trait Acked {
    const WHO: &'static str;
    fn accepted(&self) -> bool;
    fn effective_k(&self) -> u64;
    fn reason(&self) -> &str;
}

impl Acked for ParamResponse {
    const WHO: &'static str = "plant";
    fn accepted(&self) -> bool {
        self.accepted == 1
    }
    fn effective_k(&self) -> u64 {
        self.effective_k
    }
    fn reason(&self) -> &str {
        read_str(&self.reason)
    }
}

impl Acked for SettingsResponse {
    const WHO: &'static str = "controller";
    fn accepted(&self) -> bool {
        self.accepted == 1
    }
    fn effective_k(&self) -> u64 {
        self.effective_k
    }
    fn reason(&self) -> &str {
        read_str(&self.reason)
    }
}

/// What became of a request, as the client knows it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Sent<'a, A> {
    Answered(&'a A),
    Unreachable,
    NotDelivered,
}

/// Settings as one line: `scheme = "tdc"; gains.pole = 15`.
pub fn one_line(t: &toml::Table) -> String {
    fn flat(prefix: &str, t: &toml::Table, out: &mut Vec<String>) {
        for (k, v) in t {
            let key = if prefix.is_empty() {
                k.clone()
            } else {
                format!("{prefix}.{k}")
            };
            match v {
                toml::Value::Table(sub) => flat(&key, sub, out),
                v => out.push(format!("{key} = {v}")),
            }
        }
    }
    let mut out = Vec::new();
    flat("", t, &mut out);
    out.join("; ")
}

/// The report's controller changes: each switch the telemetry flagged (k, t: the first
/// command under the new settings), with the settings the controller published for it
/// ([`one_line`] of its TOML): the last published change that holds from k or before and is
/// not taken by an earlier switch. Where none was received (a monitor that attached after it, a
/// controller of an earlier version) the line says so.
pub fn controller_changes(
    flagged: &[crate::events::SettingsChange],
    published: &[(u64, String)],
) -> Vec<(u64, f64, String)> {
    let mut published: Vec<&(u64, String)> = published.iter().collect();
    published.sort_by_key(|(k, _)| *k);
    let mut next = 0;
    flagged
        .iter()
        .map(|c| {
            let mut found = None;
            while next < published.len() && published[next].0 <= c.k {
                found = Some(&published[next].1);
                next += 1;
            }
            let text = match found {
                Some(t) => match toml::from_str::<toml::Table>(t) {
                    Ok(table) => one_line(&table),
                    Err(e) => format!("settings not readable: {e}"),
                },
                None => "settings not received".to_string(),
            };
            (c.k, c.t, text)
        })
        .collect()
}

/// An entry's plant parameters as the report writes them: `ZZ1R = 8, payload.mass = 2`.
pub fn set_text(set: &std::collections::BTreeMap<String, f64>) -> String {
    set.iter()
        .map(|(n, v)| format!("{n} = {v}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The line of the lockstep's report for an entry it applied at cycle k (as the launcher's
/// [`describe`] says what a live plant acknowledged).
pub fn describe_applied(e: &TimelineEntry, k: u64) -> String {
    format!(
        "t = {:.3} s: {} applied from k = {k}",
        e.t,
        set_text(&e.set)
    )
}

/// The report's line for an entry's plant parameters (`A` = [`ParamResponse`]) or controller
/// settings ([`SettingsResponse`]).
pub fn describe<A: Acked>(e: &TimelineEntry, outcome: Sent<'_, A>, error: &str) -> String {
    let head = if A::WHO == "plant" {
        format!("t = {:.3} s: {}", e.t, set_text(&e.set))
    } else {
        let c = e.controller.clone().unwrap_or_default();
        format!("t = {:.3} s: controller {{ {} }}", e.t, one_line(&c))
    };
    match outcome {
        Sent::Answered(r) if r.accepted() => {
            format!("{head} accepted, holds from k = {}", r.effective_k())
        }
        Sent::Answered(r) => format!("{head} REJECTED: {}", r.reason()),
        Sent::Unreachable => format!("{head} unknown: {} unreachable", A::WHO),
        Sent::NotDelivered => format!("{head} not delivered: {error}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::write_str;

    #[test]
    fn controller_changes_take_the_published_settings_of_their_k() {
        use crate::events::SettingsChange;
        let flagged = [
            SettingsChange { k: 1002, t: 1.002 },
            SettingsChange { k: 1500, t: 1.5 },
            SettingsChange { k: 2000, t: 2.0 },
        ];
        let published = [
            (1500, "scheme = \"mf\"\n".to_string()),
            (1002, "scheme = \"tdc\"\n[gains]\npole = 15.0\n".to_string()),
            (2000, "scheme = [".to_string()),
        ];
        let c = controller_changes(&flagged, &published);
        assert_eq!(
            c[0],
            (1002, 1.002, "gains.pole = 15.0; scheme = \"tdc\"".into())
        );
        assert_eq!(c[1], (1500, 1.5, "scheme = \"mf\"".into()));
        assert!(c[2].2.starts_with("settings not readable"), "{}", c[2].2);
        let c = controller_changes(&flagged[..1], &[]);
        assert_eq!(c[0].2, "settings not received");
        // a switch answered a few cycles after the k it holds from takes that change; one
        // published after its k is not its own
        let c = controller_changes(
            &flagged[..2],
            &[
                (999, "scheme = \"tdc\"".into()),
                (1501, "scheme = \"pid\"".into()),
            ],
        );
        assert_eq!(c[0].2, "scheme = \"tdc\"");
        assert_eq!(c[1].2, "settings not received");
    }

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
            controller: toml::from_str("scheme = \"tdc\"\ngains.pole = 15").ok(),
        };
        let ok = ParamResponse {
            accepted: 1,
            effective_k: 2001,
            ..ParamResponse::default()
        };
        assert_eq!(
            describe(&e, Sent::Answered(&ok), ""),
            "t = 2.000 s: ZZ1R = 8 accepted, holds from k = 2001"
        );
        assert_eq!(
            describe_applied(&e, 2000),
            "t = 2.000 s: ZZ1R = 8 applied from k = 2000"
        );
        let two = [("ZZ1R".to_string(), 8.5), ("payload.mass".to_string(), 2.0)];
        assert_eq!(
            set_text(&two.into_iter().collect()),
            "ZZ1R = 8.5, payload.mass = 2"
        );
        let mut no = ParamResponse::default();
        write_str(&mut no.reason, "ZZ1R = -1: inertia");
        assert!(describe(&e, Sent::Answered(&no), "").ends_with("REJECTED: ZZ1R = -1: inertia"));
        assert!(describe::<ParamResponse>(&e, Sent::Unreachable, "")
            .ends_with("unknown: plant unreachable"));
        assert!(describe::<ParamResponse>(&e, Sent::NotDelivered, "gone")
            .ends_with("not delivered: gone"));
        let ok = SettingsResponse {
            accepted: 1,
            effective_k: 4000,
            ..SettingsResponse::default()
        };
        assert_eq!(
            describe(&e, Sent::Answered(&ok), ""),
            "t = 2.000 s: controller { gains.pole = 15; scheme = \"tdc\" } accepted, holds from k = 4000"
        );
        assert!(describe::<SettingsResponse>(&e, Sent::Unreachable, "")
            .ends_with("unknown: controller unreachable"));
    }
}
