//! Real-time process settings and the monotonic clock (the only OS-facing module of `common`).
//!
//! Each setting the machine refuses is reported, and the process goes on without it: a run on a
//! machine without SCHED_FIFO is still a run, and its report says so.

use serde::Deserialize;

/// Per-process real-time settings.
#[derive(Debug, Clone, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct RtConfig {
    /// Pin to this CPU (core_affinity index).
    #[serde(default)]
    pub cpu: Option<usize>,
    /// SCHED_FIFO priority 1..=99; none: stay SCHED_OTHER.
    #[serde(default)]
    pub fifo_priority: Option<i32>,
    /// Lock all current and future pages in memory.
    #[serde(default)]
    pub mlockall: bool,
    /// Timer slack, ns (Linux default 50 000; SCHED_FIFO threads have none).
    #[serde(default)]
    pub timer_slack_ns: Option<u64>,
}

impl RtConfig {
    /// The plant owns the clock: FIFO 80, locked memory, 1 ns slack.
    pub fn plant_default() -> Self {
        Self {
            cpu: None,
            fifo_priority: Some(80),
            mlockall: true,
            timer_slack_ns: Some(1),
        }
    }
    /// The controller answers within the plant's cycle: FIFO 70, locked memory, 1 ns slack.
    pub fn controller_default() -> Self {
        Self {
            cpu: None,
            fifo_priority: Some(70),
            mlockall: true,
            timer_slack_ns: Some(1),
        }
    }

    /// Checks ranges (not whether the machine permits them).
    pub fn validate(&self) -> Result<(), String> {
        if let Some(p) = self.fifo_priority {
            if !(1..=99).contains(&p) {
                return Err(format!("fifo_priority: must be 1..=99, got {p}"));
            }
        }
        if let Some(c) = self.cpu {
            if c >= 1024 {
                return Err(format!("cpu: {c} is not a CPU index"));
            }
        }
        Ok(())
    }
}

/// What was actually applied.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RtReport {
    pub cpu: Option<usize>,
    pub policy: String,
    pub priority: i32,
    pub mlockall: bool,
    pub timer_slack_ns: Option<u64>,
    /// One line per refused setting.
    pub refused: Vec<String>,
}

impl RtReport {
    /// One line: `policy=SCHED_FIFO prio=80 cpu=1 mlockall=yes slack=1ns`.
    pub fn summary(&self) -> String {
        format!(
            "policy={} prio={} cpu={} mlockall={} slack={}",
            self.policy,
            self.priority,
            self.cpu
                .map(|c| c.to_string())
                .unwrap_or_else(|| "any".into()),
            if self.mlockall { "yes" } else { "no" },
            self.timer_slack_ns
                .map(|s| format!("{s}ns"))
                .unwrap_or_else(|| "default".into())
        )
    }
}

/// Applies `cfg` to the calling thread (and, for mlockall, the process).
pub fn apply(cfg: &RtConfig) -> RtReport {
    let mut rep = RtReport::default();
    if let Some(cpu) = cfg.cpu {
        let ids = core_affinity::get_core_ids().unwrap_or_default();
        match ids.iter().find(|c| c.id == cpu) {
            Some(id) if core_affinity::set_for_current(*id) => rep.cpu = Some(cpu),
            Some(_) => rep
                .refused
                .push(format!("cpu {cpu}: the kernel refused the affinity")),
            None => rep.refused.push(format!(
                "cpu {cpu}: no such CPU (this machine has {})",
                ids.len()
            )),
        }
    }
    if let Some(slack) = cfg.timer_slack_ns {
        // SAFETY: prctl(PR_SET_TIMERSLACK) takes an unsigned long and touches no memory of ours.
        let r = unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, slack as libc::c_ulong, 0, 0, 0) };
        if r == 0 {
            rep.timer_slack_ns = Some(slack);
        } else {
            rep.refused.push(format!(
                "timer slack {slack} ns: {}",
                std::io::Error::last_os_error()
            ));
        }
    }
    if let Some(prio) = cfg.fifo_priority {
        let param = libc::sched_param {
            sched_priority: prio,
        };
        // SAFETY: param is a valid sched_param that outlives the call; pid 0 is this thread.
        let r = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
        if r != 0 {
            rep.refused.push(format!(
                "SCHED_FIFO priority {prio}: {}",
                std::io::Error::last_os_error()
            ));
        }
    }
    if cfg.mlockall {
        // SAFETY: mlockall takes flags only.
        let r = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
        if r == 0 {
            rep.mlockall = true;
        } else {
            rep.refused
                .push(format!("mlockall: {}", std::io::Error::last_os_error()));
        }
    }
    let (policy, priority) = current_policy();
    rep.policy = policy;
    rep.priority = priority;
    rep
}

/// The calling thread's scheduling policy name and priority.
pub fn current_policy() -> (String, i32) {
    // SAFETY: sched_getscheduler(0) queries this thread; sched_getparam writes into `p`.
    let pol = unsafe { libc::sched_getscheduler(0) };
    let mut p = libc::sched_param { sched_priority: 0 };
    unsafe { libc::sched_getparam(0, &mut p) };
    (policy_name(pol).to_string(), p.sched_priority)
}

/// The name of a scheduling policy as `sched_getscheduler` returns it (-1: the process is gone).
pub fn policy_name(pol: i32) -> &'static str {
    match pol {
        libc::SCHED_FIFO => "SCHED_FIFO",
        libc::SCHED_RR => "SCHED_RR",
        libc::SCHED_OTHER => "SCHED_OTHER",
        libc::SCHED_BATCH => "SCHED_BATCH",
        libc::SCHED_IDLE => "SCHED_IDLE",
        -1 => "gone",
        _ => "unknown",
    }
}

/// Puts the calling thread back on SCHED_OTHER (after a measurement that ran at SCHED_FIFO).
pub fn back_to_sched_other() {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: param is a valid sched_param for the call; pid 0 is this thread.
    unsafe { libc::sched_setscheduler(0, libc::SCHED_OTHER, &param) };
}

/// CLOCK_MONOTONIC in ns.
#[inline]
pub fn now_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: ts is a valid timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until the absolute CLOCK_MONOTONIC time `t_ns` (returns at once if it has passed).
#[inline]
pub fn sleep_until_ns(t_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (t_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (t_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: ts is valid; a null remainder is allowed with TIMER_ABSTIME.
        let r = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        if r != libc::EINTR {
            break;
        }
    }
}

/// Machine facts for a report's setup block.
pub fn machine_summary() -> Vec<(String, String)> {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into());
    let kernel = std::fs::read_to_string("/proc/sys/kernel/osrelease")
        .map(|s| s.trim().to_string())
        .unwrap_or_default();
    let cores = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(0);
    let rt_runtime = std::fs::read_to_string("/proc/sys/kernel/sched_rt_runtime_us")
        .map(|s| s.trim().to_string())
        .unwrap_or_default();
    vec![
        ("cpu".into(), cpu),
        ("cores".into(), cores.to_string()),
        ("kernel".into(), kernel),
        ("sched_rt_runtime_us".into(), rt_runtime),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn out_of_range_priority_is_a_config_error() {
        let cfg = RtConfig {
            fifo_priority: Some(120),
            ..Default::default()
        };
        assert!(cfg.validate().unwrap_err().contains("fifo_priority"));
    }

    #[test]
    fn sleeping_to_a_past_deadline_returns() {
        let t = now_ns();
        sleep_until_ns(t.saturating_sub(1_000_000));
        assert!(now_ns() >= t);
    }
}

static STOP: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

extern "C" fn on_stop_signal(_sig: libc::c_int) {
    STOP.store(true, std::sync::atomic::Ordering::Relaxed);
}

/// Makes SIGINT and SIGTERM set a flag ([`stop_requested`]) instead of killing the process, so a
/// loop can end its run cleanly (reports written, iceoryx2 resources released).
pub fn install_stop_handler() {
    // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
    unsafe {
        libc::signal(
            libc::SIGINT,
            on_stop_signal as *const () as libc::sighandler_t,
        );
        libc::signal(
            libc::SIGTERM,
            on_stop_signal as *const () as libc::sighandler_t,
        );
    }
}

/// Whether SIGINT or SIGTERM arrived since [`install_stop_handler`].
#[inline]
pub fn stop_requested() -> bool {
    STOP.load(std::sync::atomic::Ordering::Relaxed)
}

/// How a process waits for the message that ends its wait (a command at the plant, a sample at
/// the controller).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum WaitMode {
    /// Block on an iceoryx2 event (the sender notifies after publishing). No CPU while waiting.
    #[default]
    Event,
    /// Busy-poll the subscriber: the lowest median, a core burnt, the worst tails on 2 cores.
    Poll,
    /// Poll, sleeping `poll_sleep_us` between looks.
    SleepPoll,
}

impl std::str::FromStr for WaitMode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "event" => Ok(Self::Event),
            "poll" => Ok(Self::Poll),
            "sleep-poll" => Ok(Self::SleepPoll),
            _ => Err(format!("unknown wait mode {s:?} (event, poll, sleep-poll)")),
        }
    }
}
