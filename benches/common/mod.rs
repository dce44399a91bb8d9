//! Inputs shared by the benches. Everything here comes from the repository (bundled recordings)
//! or is generated, so the benches run on a fresh checkout.

#![allow(dead_code)]

use evstream::event::{Event, SensorSize, TimeDelta, Timestamp};
use evstream::io::ecd::EcdReader;
use evstream::sim::{MovingEdges, noise};

/// Reads a bundled ECD slice (`data/ecd/<name>/events.txt`).
pub fn bundled(name: &str) -> Vec<Event> {
    let path = format!("{}/data/ecd/{name}/events.txt", env!("CARGO_MANIFEST_DIR"));
    EcdReader::open(&path)
        .unwrap_or_else(|e| panic!("{path}: {e}"))
        .flat_map(|p| p.unwrap_or_else(|e| panic!("{path}: {e}")))
        .collect()
}

/// `base` repeated until it holds at least `min_events`, copy k shifted in time by
/// k · (span + 1 ms), where span is the base's first-to-last time: a long real stream with the
/// statistics of the recording. `scripts/bench_baf_vs_dv.py` builds the same stream.
pub fn repeated(base: &[Event], min_events: usize) -> Vec<Event> {
    let span = base.last().unwrap().t - base[0].t + TimeDelta::from_millis(1);
    let copies = min_events.div_ceil(base.len());
    let mut out = Vec::with_capacity(copies * base.len());
    for k in 0..copies as i64 {
        out.extend(base.iter().map(|e| Event {
            t: e.t + span * k,
            ..*e
        }));
    }
    out
}

/// The bundled shapes_rotation slice (DAVIS240C) repeated to ≥ 5 M events.
pub fn real_5m() -> (SensorSize, Vec<Event>) {
    (
        SensorSize::DAVIS240,
        repeated(&bundled("shapes_rotation"), 5_000_000),
    )
}

/// Parameters of the synthetic DAVIS346 stream; `evstream sim edges` with the same values
/// writes the identical stream.
pub const SYNTH_SECONDS: i64 = 2;
/// Seed of the synthetic stream.
pub const SYNTH_SEED: u64 = 1;
/// Background-activity noise of the synthetic stream, Hz per pixel.
pub const SYNTH_NOISE_HZ: f64 = 1.0;

/// Moving edges on a DAVIS346 with 1 Hz/pixel background noise (about 5 M events).
pub fn synthetic_346() -> (SensorSize, Vec<Event>) {
    let sensor = SensorSize::DAVIS346;
    let duration = TimeDelta::from_secs(SYNTH_SECONDS);
    let signal = MovingEdges::new(sensor, duration, SYNTH_SEED).generate();
    let events = noise::add_background_activity(
        &signal,
        sensor,
        SYNTH_NOISE_HZ,
        Timestamp(0),
        duration,
        SYNTH_SEED,
    )
    .into_iter()
    .map(|l| l.event)
    .collect();
    (sensor, events)
}

/// A criterion measurement of the calling thread's CPU time
/// (`clock_gettime(CLOCK_THREAD_CPUTIME_ID)`), formatted like wall time: on a machine shared with
/// other work, wall time mostly measures how often the thread was descheduled. Elsewhere than
/// unix, wall time.
pub struct ThreadCpu;

/// CPU time consumed by the calling thread.
#[cfg(unix)]
pub fn thread_cpu_time() -> std::time::Duration {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_THREAD_CPUTIME_ID is supported on every
    // unix this crate builds for (Linux, macOS, the BSDs). On failure `ts` stays zero.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    std::time::Duration::new(ts.tv_sec as u64, ts.tv_nsec as u32)
}

/// Elsewhere, a monotonic clock (wall time).
#[cfg(not(unix))]
pub fn thread_cpu_time() -> std::time::Duration {
    use std::sync::OnceLock;
    use std::time::Instant;
    static START: OnceLock<Instant> = OnceLock::new();
    START.get_or_init(Instant::now).elapsed()
}

static WALL: criterion::measurement::WallTime = criterion::measurement::WallTime;

impl criterion::measurement::Measurement for ThreadCpu {
    type Intermediate = std::time::Duration;
    type Value = std::time::Duration;
    fn start(&self) -> std::time::Duration {
        thread_cpu_time()
    }
    fn end(&self, start: std::time::Duration) -> std::time::Duration {
        thread_cpu_time().saturating_sub(start)
    }
    fn add(&self, a: &std::time::Duration, b: &std::time::Duration) -> std::time::Duration {
        *a + *b
    }
    fn zero(&self) -> std::time::Duration {
        std::time::Duration::ZERO
    }
    fn to_f64(&self, v: &std::time::Duration) -> f64 {
        v.as_nanos() as f64
    }
    fn formatter(&self) -> &dyn criterion::measurement::ValueFormatter {
        WALL.formatter()
    }
}
