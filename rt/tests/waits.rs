//! The waits end at their deadline whatever the peer does, and a stop signal is seen. (A test
//! binary of its own: it raises SIGTERM, which sets this process's stop flag.)

use rt::{now_ns, wait_readable_until, Woke};

fn pipe() -> (i32, i32) {
    let mut fds = [0i32; 2];
    // SAFETY: fds has room for the two descriptors pipe writes.
    assert_eq!(unsafe { libc::pipe(fds.as_mut_ptr()) }, 0);
    (fds[0], fds[1])
}

#[test]
fn a_wait_on_a_silent_peer_ends_at_its_deadline_not_at_a_tick() {
    let (r, _w) = pipe();
    // 300 µs, and 500 ns (which SO_RCVTIMEO would have read as "forever"): both end.
    for wait_ns in [300_000u64, 500] {
        let t0 = now_ns();
        assert_eq!(wait_readable_until(r, t0 + wait_ns), Woke::Deadline);
        let took = now_ns() - t0;
        assert!(
            took >= wait_ns,
            "returned {took} ns into a {wait_ns} ns wait"
        );
    }
    // A deadline already past does not block.
    assert_eq!(wait_readable_until(r, now_ns() - 1), Woke::Deadline);
}

#[test]
fn a_readable_descriptor_ends_the_wait_at_once() {
    let (r, w) = pipe();
    // SAFETY: writes one byte from a valid buffer to the pipe's write end.
    assert_eq!(unsafe { libc::write(w, [1u8].as_ptr().cast(), 1) }, 1);
    assert_eq!(
        wait_readable_until(r, now_ns() + 10_000_000_000),
        Woke::Readable
    );
}

#[test]
fn sigterm_sets_the_stop_flag_and_interrupts_a_blocked_wait() {
    rt::install_stop_handler();
    let (r, _w) = pipe();
    // SAFETY: pthread_self is this thread.
    let me = unsafe { libc::pthread_self() } as usize;
    let t = std::thread::spawn(move || {
        std::thread::sleep(std::time::Duration::from_millis(50));
        // SAFETY: signals a live thread of this process (the test thread waits below).
        unsafe { libc::pthread_kill(me as libc::pthread_t, libc::SIGTERM) };
    });
    let woke = wait_readable_until(r, now_ns() + 10_000_000_000);
    t.join().unwrap();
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
