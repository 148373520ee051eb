//! Real-time process settings, the monotonic clock, stop signals and waiting: the OS shell of
//! every process. The math crates never call it; time reaches them as an argument.
//!
//! Each setting the machine refuses is reported, and the process goes on without it: a run on a
//! machine without SCHED_FIFO is still a run, and its report says so.

pub mod latency;

use serde::Deserialize;

/// Per-process real-time settings.
#[derive(Debug, Clone, Deserialize, PartialEq)]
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
    /// How the process waits for the message that ends its wait (plant: command k; controller:
    /// sample k). The monitor ignores it.
    #[serde(default)]
    pub wait: WaitMode,
    /// Sleep between looks in `sleep-poll` mode, µs.
    #[serde(default = "default_poll_sleep_us")]
    pub poll_sleep_us: u64,
}

fn default_poll_sleep_us() -> u64 {
    20
}

/// Command-line overrides of a process's `[rt.<process>]` section, merged by
/// [`RtConfig::with_overrides`] (one rule for every process).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RtOverrides {
    /// SCHED_FIFO priority; 0 means SCHED_OTHER.
    pub fifo_priority: Option<i32>,
    pub cpu: Option<usize>,
    pub wait: Option<WaitMode>,
}

impl Default for RtConfig {
    /// SCHED_OTHER, no pinning, no locking, default slack, event wait.
    fn default() -> Self {
        Self {
            cpu: None,
            fifo_priority: None,
            mlockall: false,
            timer_slack_ns: None,
            wait: WaitMode::default(),
            poll_sleep_us: default_poll_sleep_us(),
        }
    }
}

/// A `[rt.<process>]` value out of range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RtConfigError {
    #[error("fifo_priority: must be 1..=99, got {0}")]
    Priority(i32),
    #[error("cpu: {0} is not a CPU index")]
    Cpu(usize),
    #[error("poll_sleep_us: must be 1..=1000, got {0}")]
    PollSleep(u64),
}

impl RtConfig {
    /// The plant owns the clock: FIFO 80, locked memory, 1 ns slack.
    pub fn plant_default() -> Self {
        Self {
            fifo_priority: Some(80),
            mlockall: true,
            timer_slack_ns: Some(1),
            ..Self::default()
        }
    }
    /// The controller answers within the plant's cycle: FIFO 70, locked memory, 1 ns slack.
    pub fn controller_default() -> Self {
        Self {
            fifo_priority: Some(70),
            mlockall: true,
            timer_slack_ns: Some(1),
            ..Self::default()
        }
    }

    /// This config with command-line overrides applied (priority 0: SCHED_OTHER), validated.
    pub fn with_overrides(&self, o: &RtOverrides) -> Result<Self, RtConfigError> {
        let mut c = self.clone();
        if let Some(p) = o.fifo_priority {
            c.fifo_priority = (p > 0).then_some(p);
        }
        if o.cpu.is_some() {
            c.cpu = o.cpu;
        }
        if let Some(w) = o.wait {
            c.wait = w;
        }
        c.validate()?;
        Ok(c)
    }

    /// Checks ranges (not whether the machine permits them).
    pub fn validate(&self) -> Result<(), RtConfigError> {
        if let Some(p) = self.fifo_priority {
            if !(1..=99).contains(&p) {
                return Err(RtConfigError::Priority(p));
            }
        }
        if let Some(c) = self.cpu {
            if c >= 1024 {
                return Err(RtConfigError::Cpu(c));
            }
        }
        if !(1..=1000).contains(&self.poll_sleep_us) {
            return Err(RtConfigError::PollSleep(self.poll_sleep_us));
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
        // EINTR: a stop signal; the caller looks at the flag, a period at most later.
        if r != libc::EINTR || stop_requested() {
            break;
        }
    }
}

/// The cyclictest-like timer floor, the one of every report and benchmark: an absolute
/// `clock_nanosleep` every `period_ns` from one period after the call; each tick's wake-up
/// latency (ns past its target) goes to `tick(k, latency_ns)`, until it returns false.
pub fn timer_floor(period_ns: u64, mut tick: impl FnMut(u64, u64) -> bool) {
    let t0 = now_ns() + period_ns;
    let mut k = 0u64;
    loop {
        let target = t0 + k * period_ns;
        sleep_until_ns(target);
        if !tick(k, now_ns().saturating_sub(target)) {
            return;
        }
        k += 1;
    }
}

/// Scheduling of a live process, read back from the kernel: policy, priority, affinity, locked memory.
pub fn proc_sched(pid: i32) -> String {
    // SAFETY: the calls take a pid and write only into locals.
    let pol = unsafe { libc::sched_getscheduler(pid) };
    let mut p = libc::sched_param { sched_priority: 0 };
    unsafe { libc::sched_getparam(pid, &mut p) };
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    let ok =
        unsafe { libc::sched_getaffinity(pid, std::mem::size_of::<libc::cpu_set_t>(), &mut set) }
            == 0;
    let cpus: Vec<String> = if ok {
        (0..64)
            .filter(|c| unsafe { libc::CPU_ISSET(*c, &set) })
            .map(|c| c.to_string())
            .collect()
    } else {
        vec![]
    };
    let vmlck = std::fs::read_to_string(format!("/proc/{pid}/status"))
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmLck:"))
                .map(|l| l[6..].trim().to_string())
        })
        .unwrap_or_else(|| "?".into());
    let name = policy_name(pol);
    format!(
        "pid {pid}: {name} prio {} cpus [{}] locked {vmlck}",
        p.sched_priority,
        cpus.join(",")
    )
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

static STOP: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

extern "C" fn on_stop_signal(_sig: libc::c_int) {
    STOP.store(true, std::sync::atomic::Ordering::Relaxed);
}

/// Makes SIGINT and SIGTERM set a flag ([`stop_requested`]) instead of killing the process, so a
/// loop can end its run cleanly (reports written, iceoryx2 resources released).
///
/// The handler is installed with `sigaction` and without `SA_RESTART`: a blocking call of the
/// receiving thread returns `EINTR` instead of being restarted (with `libc::signal`'s implied
/// `SA_RESTART` a blocked `recvfrom` never came back to look at the flag). Every wait of this
/// crate is also bounded ([`wait_readable_until`]), so a signal delivered to another thread is
/// seen within one wait.
pub fn install_stop_handler() {
    // SAFETY: `act` is fully initialised (zeroed, then handler, empty mask, no flags) and
    // outlives the calls; the handler only stores to an atomic, which is async-signal-safe.
    unsafe {
        let mut act: libc::sigaction = std::mem::zeroed();
        act.sa_sigaction = on_stop_signal as *const () as libc::sighandler_t;
        libc::sigemptyset(&mut act.sa_mask);
        act.sa_flags = 0;
        libc::sigaction(libc::SIGINT, &act, std::ptr::null_mut());
        libc::sigaction(libc::SIGTERM, &act, std::ptr::null_mut());
    }
}

/// Whether SIGINT or SIGTERM arrived since [`install_stop_handler`].
#[inline]
pub fn stop_requested() -> bool {
    STOP.load(std::sync::atomic::Ordering::Relaxed)
}

/// Why [`wait_readable_until`] returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Woke {
    /// The descriptor is readable.
    Readable,
    /// The absolute deadline passed.
    Deadline,
    /// A signal interrupted the wait (look at [`stop_requested`]).
    Interrupted,
}

/// Blocks until `fd` is readable or CLOCK_MONOTONIC reaches `deadline_ns`, whichever is first.
///
/// The timeout goes to `ppoll` as a `timespec`, which the kernel runs on a high-resolution timer:
/// it is neither rounded up to the scheduler tick (as a socket's `SO_RCVTIMEO`, which iceoryx2's
/// `Listener::timed_wait` uses, is: 4 ms on a 250 Hz kernel) nor turned into "forever" when it
/// is below a microsecond. A deadline in the past returns [`Woke::Deadline`] without blocking.
/// Allocation-free; the caller drains the descriptor.
pub fn wait_readable_until(fd: i32, deadline_ns: u64) -> Woke {
    let now = now_ns();
    if now >= deadline_ns {
        return Woke::Deadline;
    }
    let left = deadline_ns - now;
    let ts = libc::timespec {
        tv_sec: (left / 1_000_000_000) as libc::time_t,
        tv_nsec: (left % 1_000_000_000) as libc::c_long,
    };
    let mut pfd = libc::pollfd {
        fd,
        events: libc::POLLIN,
        revents: 0,
    };
    // SAFETY: one valid pollfd, a valid timespec, no signal mask change (null).
    let r = unsafe { libc::ppoll(&mut pfd, 1, &ts, std::ptr::null()) };
    if r > 0 {
        Woke::Readable
    } else if r == 0 {
        Woke::Deadline
    } else {
        Woke::Interrupted
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integer_overflow_panics_in_the_build_the_tests_run() {
        // `overflow-checks = true` in the workspace's release profile (the documented build):
        // an overflow is a bug to be caught, not a wrap to be lived with.
        let x: u64 = std::hint::black_box(u64::MAX);
        let r = std::panic::catch_unwind(|| x + std::hint::black_box(1));
        assert!(r.is_err(), "u64::MAX + 1 wrapped to {:?}", r.ok());
    }

    #[test]
    fn out_of_range_priority_is_a_config_error() {
        let cfg = RtConfig {
            fifo_priority: Some(120),
            ..Default::default()
        };
        assert_eq!(cfg.validate(), Err(RtConfigError::Priority(120)));
    }

    #[test]
    fn overrides_replace_the_file_and_zero_priority_means_sched_other() {
        let base = RtConfig::plant_default();
        let o = RtOverrides {
            fifo_priority: Some(0),
            cpu: Some(1),
            wait: Some(WaitMode::Poll),
        };
        let c = base.with_overrides(&o).unwrap();
        assert_eq!(
            (c.fifo_priority, c.cpu, c.wait),
            (None, Some(1), WaitMode::Poll)
        );
        assert!(c.mlockall, "what is not overridden stays");
        let bad = RtOverrides {
            fifo_priority: Some(200),
            ..Default::default()
        };
        assert_eq!(base.with_overrides(&bad), Err(RtConfigError::Priority(200)));
    }

    #[test]
    fn sleeping_to_a_past_deadline_returns_at_once() {
        // A deadline 1 s in the past must not sleep at all: well under the 1 s it would take
        // if the time were taken as relative.
        let t = now_ns();
        sleep_until_ns(t.saturating_sub(1_000_000_000));
        assert!(now_ns() - t < 500_000_000);
    }
}
