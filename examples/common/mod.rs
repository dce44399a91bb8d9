//! What the timing examples share: the calling thread's CPU time.
//!
//! The examples that report ns/event time in thread CPU time rather than wall time: on a machine
//! shared with other work, wall time mostly measures how often the thread was descheduled.

/// CPU time consumed by the calling thread so far, nanoseconds
/// (`clock_gettime(CLOCK_THREAD_CPUTIME_ID)`). Elsewhere than unix, a monotonic clock (wall
/// time) started at the first call.
#[cfg(unix)]
pub fn thread_cpu_ns() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec for the duration of the call; clock_gettime
    // only writes it. The result is checked.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    assert_eq!(rc, 0, "clock_gettime(CLOCK_THREAD_CPUTIME_ID) failed");
    ts.tv_sec as f64 * 1e9 + ts.tv_nsec as f64
}

/// Elsewhere than unix: a monotonic clock (wall time) started at the first call.
#[cfg(not(unix))]
pub fn thread_cpu_ns() -> f64 {
    use std::sync::OnceLock;
    use std::time::Instant;
    static START: OnceLock<Instant> = OnceLock::new();
    START.get_or_init(Instant::now).elapsed().as_nanos() as f64
}
