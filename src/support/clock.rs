//! CLOCK_MONOTONIC in ns: one clock every process on the host shares, for sensor
//! timestamps and one-way latencies; and the process's CPU time, for costs.

pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid timespec to write; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Pacing speeds a simulator or replay accepts: simulated or recorded seconds per
/// wall-clock second (a hundredth to a thousand times real time; unpaced runs have
/// their own switch). Outside, deadlines stop being representable or meaningful.
pub const PACING_SPEED_RANGE: std::ops::RangeInclusive<f64> = 0.01..=1000.0;

/// CPU time this process has used (all threads, user and system), s.
pub fn process_cpu_s() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid timespec to write; the process CPU clock exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}
