//! The waits end at their deadline whatever the peer does, and a stop signal is seen. (A test
//! binary of its own: it raises SIGTERM, which sets this process's stop flag.)

use rt::{now_ns, wait_readable_until, Woke};

fn pipe() -> (i32, i32) {
    let mut fds = [0i32; 2];
    // SAFETY: fds has room for the two descriptors pipe writes.
    assert_eq!(unsafe { libc::pipe(fds.as_mut_ptr()) }, 0);
    (fds[0], fds[1])
}

/// Runs `f` on a thread of its own and gives its result, or fails the test if it has not
/// returned within `limit` (a wait that never returns must fail, not hang the suite).
fn within<T: Send + 'static>(
    limit: std::time::Duration,
    f: impl FnOnce() -> T + Send + 'static,
) -> T {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(f());
    });
    rx.recv_timeout(limit)
        .unwrap_or_else(|_| panic!("the wait did not return within {limit:?}"))
}

#[test]
fn a_wait_on_a_silent_peer_ends_at_its_deadline_not_at_a_tick() {
    let (r, _w) = pipe();
    // 300 µs, and 500 ns (which SO_RCVTIMEO would have read as "forever"): each ends, never
    // early. A wait rounded up to the scheduler tick (4 ms at 250 Hz) would take at least that
    // every time; this host stalls now and then, so it is the shortest of 50 tries that must be
    // under 2 ms, not each one.
    for wait_ns in [300_000u64, 500] {
        let took: Vec<u64> = within(std::time::Duration::from_secs(10), move || {
            (0..50)
                .map(|_| {
                    let t0 = now_ns();
                    assert_eq!(wait_readable_until(r, t0 + wait_ns), Woke::Deadline);
                    now_ns() - t0
                })
                .collect()
        });
        let shortest = *took.iter().min().unwrap();
        assert!(
            shortest >= wait_ns,
            "returned {shortest} ns into a {wait_ns} ns wait"
        );
        assert!(
            shortest < 2_000_000,
            "the shortest of 50 waits of {wait_ns} ns took {shortest} ns: rounded up to a tick?"
        );
    }
    // A deadline already past does not block.
    assert_eq!(
        within(std::time::Duration::from_secs(5), move || {
            wait_readable_until(r, now_ns() - 1)
        }),
        Woke::Deadline
    );
}

#[test]
fn a_readable_descriptor_ends_the_wait_at_once() {
    let (r, w) = pipe();
    // SAFETY: writes one byte from a valid buffer to the pipe's write end.
    assert_eq!(unsafe { libc::write(w, [1u8].as_ptr().cast(), 1) }, 1);
    assert_eq!(
        within(std::time::Duration::from_secs(5), move || {
            wait_readable_until(r, now_ns() + 10_000_000_000)
        }),
        Woke::Readable
    );
}

/// The system call thread `tid` of this process is blocked in (`/proc/self/task/TID/syscall`'s
/// first field), or None while it runs.
fn blocked_in(tid: i32) -> Option<i64> {
    let s = std::fs::read_to_string(format!("/proc/self/task/{tid}/syscall")).ok()?;
    s.split_whitespace().next()?.parse().ok()
}

#[test]
fn sigterm_sets_the_stop_flag_and_interrupts_a_blocked_wait() {
    rt::install_stop_handler();
    let (r, _w) = pipe();
    let (tx, rx) = std::sync::mpsc::channel();
    let waiter = std::thread::spawn(move || {
        // SAFETY: gettid and pthread_self take no arguments and name this thread.
        tx.send((unsafe { libc::gettid() }, unsafe { libc::pthread_self() }
            as usize))
            .unwrap();
        wait_readable_until(r, now_ns() + 10_000_000_000)
    });
    let (tid, pthread) = rx.recv().unwrap();
    // Signal it only once it is inside ppoll (not by a sleep that guesses so): a signal that
    // came before would leave it blocked for the whole 10 s, and the test would not check the
    // interruption it names.
    let until = std::time::Instant::now() + std::time::Duration::from_secs(5);
    while blocked_in(tid) != Some(libc::SYS_ppoll) {
        assert!(
            std::time::Instant::now() < until,
            "the waiter never blocked in ppoll ({:?})",
            blocked_in(tid)
        );
        std::thread::sleep(std::time::Duration::from_micros(200));
    }
    // SAFETY: signals a live thread of this process (blocked in ppoll, checked above).
    unsafe { libc::pthread_kill(pthread as libc::pthread_t, libc::SIGTERM) };
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || tx.send(waiter.join().unwrap()));
    let woke = rx
        .recv_timeout(std::time::Duration::from_secs(5))
        .expect("the signalled wait did not return: it was restarted or the signal lost");
    assert_eq!(woke, Woke::Interrupted, "the wait was not restarted");
    assert!(rt::stop_requested());
}

#[test]
fn integer_overflow_panics_in_the_build_the_tests_run() {
    // The release profile has overflow-checks = true (Cargo.toml): an overflow is a bug to see,
    // not a value to wrap.
    let x: u8 = std::hint::black_box(255);
    assert!(
        std::panic::catch_unwind(|| x + 1).is_err(),
        "overflow checks are off"
    );
}
