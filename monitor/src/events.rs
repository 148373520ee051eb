//! What happened in a run, at the k it happened, derived from the joined cycles in k order:
//! parameter changes (epoch steps), safe-torque periods, periods without the controller's answer,
//! plant restarts, and peer deaths (reported by the process shell, which watches the nodes).
//! The report, `summary.json` and the recording list these; their counts agree with the
//! timing histograms because both consume the same ordered cycles.

use crate::cycle::Cycle;
use protocol::flags;
use serde::Serialize;

/// A stretch of consecutive cycles [start_k, end_k].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Period {
    pub start_k: u64,
    pub end_k: u64,
    pub cycles: u64,
}

/// A parameter change as the plant's truth shows it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Change {
    pub k: u64,
    pub t: f64,
    pub from_epoch: u64,
    pub to_epoch: u64,
}

impl Change {
    /// How the report lists it.
    pub fn describe(&self) -> String {
        format!("parameter epoch {} → {}", self.from_epoch, self.to_epoch)
    }
}

/// A switch of the controller's settings, as its telemetry flags it (`SETTINGS_CHANGE` on the
/// first command under the new settings).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SettingsChange {
    pub k: u64,
    pub t: f64,
}

/// Cycles that carried a flag: how many, and the first.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct Tally {
    pub cycles: u64,
    pub first_k: Option<u64>,
}

impl Tally {
    fn see(&mut self, k: u64, on: bool) {
        if on {
            self.cycles += 1;
            self.first_k.get_or_insert(k);
        }
    }

    /// How the report lists it: "none", or "N cycles from k = K".
    pub fn describe(&self) -> String {
        match self.first_k {
            None => "none".into(),
            Some(k) => format!("{} cycles, the first at k = {k}", self.cycles),
        }
    }
}

/// A peer that died, noticed by the shell.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Death {
    /// "plant" or "controller".
    pub who: String,
    /// The last cycle the monitor saw of the run when the death was noticed.
    pub k: u64,
    pub how: String,
}

/// The controller's commissioning: the cycles before it closed the loop
/// (`controller::commission`), and the diagonal of the M̄ it closed it with.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Commissioning {
    pub start_k: u64,
    pub end_k: u64,
    pub cycles: u64,
    /// diag M̄ of the first closed-loop cycle (empty until one is seen).
    pub scale: Vec<f64>,
    /// That cycle said some joint never answered its probes ([`flags::SCALE_UNMEASURED`]).
    pub unmeasured: bool,
}

/// The log of a run.
#[derive(Debug, Clone, Default, Serialize)]
pub struct EventLog {
    /// Each commissioning of a controller (one per controller start).
    pub commissioning: Vec<Commissioning>,
    pub changes: Vec<Change>,
    pub safe_torque: Vec<Period>,
    /// Cycles without the controller's telemetry and command (stalled, dead, or not started).
    pub controller_silent: Vec<Period>,
    /// k of the first cycle of each restarted plant.
    pub restarts: Vec<u64>,
    pub deaths: Vec<Death>,
    /// Cycles whose applied torque was clipped to an effort limit (`SATURATED`).
    pub saturated: Tally,
    /// Cycles with a joint outside its position range (`OUT_OF_RANGE`).
    pub out_of_range: Tally,
    /// Controller settings switches.
    pub controller_changes: Vec<SettingsChange>,
    #[serde(skip)]
    epoch: Option<u64>,
    #[serde(skip)]
    open_safe: Option<(u64, u64)>,
    #[serde(skip)]
    open_silent: Option<(u64, u64)>,
    #[serde(skip)]
    last_k: Option<u64>,
}

fn extend(open: &mut Option<(u64, u64)>, closed: &mut Vec<Period>, k: u64, on: bool) {
    match (open.as_mut(), on) {
        (Some((_, end)), true) if k == *end + 1 => *end = k,
        (Some(_), true) => {
            // A gap in k (lost truths) ends the stretch.
            let (s, e) = open.take().expect("checked");
            closed.push(Period {
                start_k: s,
                end_k: e,
                cycles: e - s + 1,
            });
            *open = Some((k, k));
        }
        (None, true) => *open = Some((k, k)),
        (Some(_), false) => {
            let (s, e) = open.take().expect("checked");
            closed.push(Period {
                start_k: s,
                end_k: e,
                cycles: e - s + 1,
            });
        }
        (None, false) => {}
    }
}

impl EventLog {
    /// Sees the next cycle (in k order), at run time `t` s.
    pub fn see(&mut self, c: &Cycle, t: f64) {
        let k = c.k();
        if c.restart {
            self.close();
            self.restarts.push(k);
            self.epoch = None;
        }
        self.see_plant(k, t, c.truth.epoch, c.truth.flags);
        if let Some(tel) = &c.telemetry {
            self.see_controller(k, t, tel.flags);
            let n = (tel.n as usize).min(protocol::MAX_JOINTS);
            self.see_commissioning(k, tel.flags, || {
                (0..n)
                    .map(|j| tel.m_bar[j * protocol::MAX_JOINTS + j])
                    .collect()
            });
        }
        extend(
            &mut self.open_silent,
            &mut self.controller_silent,
            k,
            c.telemetry.is_none() && c.command.is_none(),
        );
        self.last_k = Some(k);
    }

    /// The log of a lockstep run, from its rows (plant flags and epochs; no peers to lose).
    pub fn of_rows(rows: &[crate::signals::SignalRow]) -> Self {
        let mut log = EventLog::default();
        for r in rows {
            log.see_plant(r.k, r.t, r.epoch, r.flags);
            log.see_controller(r.k, r.t, r.flags);
            log.see_commissioning(r.k, r.flags, || {
                (0..r.joints)
                    .map(|j| r.m_bar[crate::signals::tri(r.joints, j, j)])
                    .collect()
            });
            log.last_k = Some(r.k);
        }
        log.close();
        log
    }

    /// What the controller's side of cycle k says.
    fn see_controller(&mut self, k: u64, t: f64, fl: u32) {
        if fl & flags::SETTINGS_CHANGE != 0 {
            self.controller_changes.push(SettingsChange { k, t });
        }
    }

    /// Commissioning cycles extend the open one (or start one); the first cycle after them
    /// gives its M̄ diagonal.
    fn see_commissioning(&mut self, k: u64, fl: u32, diag: impl FnOnce() -> Vec<f64>) {
        let on = fl & flags::COMMISSIONING != 0;
        match self.commissioning.last_mut() {
            Some(c) if on && c.scale.is_empty() && k > c.end_k => {
                c.end_k = k;
                c.cycles += 1;
            }
            Some(c) if !on && c.scale.is_empty() => {
                c.scale = diag();
                c.unmeasured = fl & flags::SCALE_UNMEASURED != 0;
            }
            _ if on => self.commissioning.push(Commissioning {
                start_k: k,
                end_k: k,
                cycles: 1,
                scale: Vec::new(),
                unmeasured: false,
            }),
            _ => {}
        }
    }

    /// What the plant's side of cycle k says: its parameter epoch and flags.
    fn see_plant(&mut self, k: u64, t: f64, epoch: u64, fl: u32) {
        if let Some(e) = self.epoch {
            if epoch != e {
                self.changes.push(Change {
                    k,
                    t,
                    from_epoch: e,
                    to_epoch: epoch,
                });
            }
        }
        self.epoch = Some(epoch);
        extend(
            &mut self.open_safe,
            &mut self.safe_torque,
            k,
            fl & flags::SAFE_TORQUE != 0,
        );
        self.saturated.see(k, fl & flags::SATURATED != 0);
        self.out_of_range.see(k, fl & flags::OUT_OF_RANGE != 0);
    }

    /// The shell noticed a dead peer.
    pub fn death(&mut self, who: &str, how: &str) {
        self.deaths.push(Death {
            who: who.to_string(),
            k: self.last_k.unwrap_or(0),
            how: how.to_string(),
        });
    }

    /// The run ended: closes open periods.
    pub fn close(&mut self) {
        for (open, closed) in [
            (&mut self.open_safe, &mut self.safe_torque),
            (&mut self.open_silent, &mut self.controller_silent),
        ] {
            if let Some((s, e)) = open.take() {
                closed.push(Period {
                    start_k: s,
                    end_k: e,
                    cycles: e - s + 1,
                });
            }
        }
    }

    /// Safe-torque cycles in all periods.
    pub fn safe_torque_cycles(&self) -> u64 {
        self.safe_torque.iter().map(|p| p.cycles).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::{Telemetry, Truth};

    fn cycle(k: u64, epoch: u64, fl: u32, answered: bool) -> Cycle {
        Cycle {
            truth: Truth {
                k,
                epoch,
                flags: fl,
                ..Truth::default()
            },
            sample: None,
            command: answered.then(|| protocol::Command {
                k,
                ..Default::default()
            }),
            telemetry: answered.then(|| Telemetry {
                k,
                ..Default::default()
            }),
            lost_before: 0,
            restart: false,
        }
    }

    #[test]
    fn a_stall_gives_one_silent_period_and_a_safe_torque_period_inside_it() {
        // Controller silent k = 100..=599 (500 cycles); with K = 20 the plant holds for the
        // first 19 misses and applies the safe torque from the 20th: k = 119..=599, 481 cycles
        // = gap − K + 1.
        let mut log = EventLog::default();
        for k in 0..1000u64 {
            let silent = (100..600).contains(&k);
            let mut fl = 0;
            if silent {
                fl |= flags::MISSED;
                if k >= 119 {
                    fl |= flags::SAFE_TORQUE;
                }
            }
            log.see(&cycle(k, u64::from(k >= 800), fl, !silent), k as f64 * 1e-3);
        }
        log.close();
        assert_eq!(
            log.controller_silent,
            vec![Period {
                start_k: 100,
                end_k: 599,
                cycles: 500
            }]
        );
        assert_eq!(
            log.safe_torque,
            vec![Period {
                start_k: 119,
                end_k: 599,
                cycles: 481
            }]
        );
        assert_eq!(log.changes.len(), 1);
        assert_eq!(
            (
                log.changes[0].k,
                log.changes[0].from_epoch,
                log.changes[0].to_epoch
            ),
            (800, 0, 1)
        );
    }

    #[test]
    fn an_open_period_is_closed_at_the_end_and_deaths_carry_the_last_k() {
        let mut log = EventLog::default();
        for k in 0..50 {
            log.see(&cycle(k, 0, 0, k < 30), 0.0);
        }
        log.death("controller", "SIGKILL");
        log.close();
        assert_eq!(
            log.controller_silent,
            vec![Period {
                start_k: 30,
                end_k: 49,
                cycles: 20
            }]
        );
        assert_eq!(log.deaths[0].k, 49);
    }

    #[test]
    fn saturated_and_out_of_range_cycles_are_counted_from_their_first_k() {
        let mut log = EventLog::default();
        for k in 0..100u64 {
            let mut fl = 0;
            // Saturated k = 10..=19 and 50 (11 cycles); out of range from 70 on (30 cycles).
            if (10..20).contains(&k) || k == 50 {
                fl |= flags::SATURATED;
            }
            if k >= 70 {
                fl |= flags::OUT_OF_RANGE;
            }
            log.see(&cycle(k, 0, fl, true), 0.0);
        }
        assert_eq!(
            log.saturated,
            Tally {
                cycles: 11,
                first_k: Some(10)
            }
        );
        assert_eq!(
            log.out_of_range.describe(),
            "30 cycles, the first at k = 70"
        );
        assert_eq!(Tally::default().describe(), "none");
    }
}
