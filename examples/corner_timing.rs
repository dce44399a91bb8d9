//! Times the corner detectors' loop alone (or the APM alone, `apm`, or the whole IM pipeline,
//! `intrusion`) on a binary
//! event file, in thread CPU time, as
//! `scripts/check_corners_against_reference.py` times the C++ references (same file format:
//! little-endian `{i64 t_us, u16 x, u16 y, u8 p, 3 pad}` records), and writes one flag per event.
//!
//! ```sh
//! cargo run --release --example corner_timing -- fa_harris|arc_star|apm|intrusion EVENTS FLAGS WxH [REPEATS]
//! ```
//!
//! Prints `ns_per_event_median <v>` and `ns_per_event_min <v>` (fresh detector per repeat; the
//! minimum is the least disturbed by other work on a shared machine) and `corners <n>`; for the
//! detectors, their [`CornerCounts`](evstream::features::fa_harris::CornerCounts) on stderr. Linux only
//! (thread CPU time through `clock_gettime`); elsewhere it falls back to wall time.

mod common;

use std::time::Instant;

use evstream::event::{Event, SensorSize, Timestamp};
use evstream::features::arc_star::{ArcStar, ArcStarParams};
use evstream::features::fa_harris::{FaHarris, FaHarrisParams};
use evstream::features::intrusion::{IntrusionMonitor, IntrusionParams};
use evstream::filter::apm::Apm;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 5 {
        eprintln!(
            "usage: corner_timing fa_harris|arc_star|apm|intrusion EVENTS FLAGS WxH [REPEATS]"
        );
        std::process::exit(2);
    }
    let sensor: SensorSize = args[4].parse().expect("WxH");
    let repeats: usize = args.get(5).map_or(1, |r| r.parse().expect("REPEATS"));
    let bytes = std::fs::read(&args[2]).expect("events file");
    let events: Vec<Event> = bytes
        .chunks_exact(16)
        .map(|r| {
            Event::new(
                Timestamp(i64::from_le_bytes(r[0..8].try_into().unwrap())),
                u16::from_le_bytes([r[8], r[9]]),
                u16::from_le_bytes([r[10], r[11]]),
                r[12] != 0,
            )
        })
        .collect();
    let mut flags = vec![0u8; events.len()];
    let mut ns = Vec::new();
    let mut counts = None;
    let _ = Instant::now();
    for _ in 0..repeats.max(1) {
        flags.fill(0);
        let start;
        match args[1].as_str() {
            "fa_harris" => {
                let mut d = FaHarris::new(sensor, FaHarrisParams::default()).unwrap();
                start = common::thread_cpu_ns();
                for (e, f) in events.iter().zip(flags.iter_mut()) {
                    *f = u8::from(d.is_corner(e));
                }
                counts = Some(d.counts());
            }
            "arc_star" => {
                let mut d = ArcStar::new(sensor, ArcStarParams::default()).unwrap();
                start = common::thread_cpu_ns();
                for (e, f) in events.iter().zip(flags.iter_mut()) {
                    *f = u8::from(d.is_corner(e));
                }
                counts = Some(d.counts());
            }
            "apm" => {
                // The attention priority map alone (the IM pipeline's parameters); a flag marks attention.
                let mut a = Apm::new(sensor, IntrusionParams::default().apm).unwrap();
                start = common::thread_cpu_ns();
                for (e, f) in events.iter().zip(flags.iter_mut()) {
                    *f = u8::from(a.attend(e));
                }
            }
            "intrusion" => {
                // The whole IM pipeline (Algorithm 1); a flag marks corners.
                let mut m = IntrusionMonitor::new(sensor, IntrusionParams::default()).unwrap();
                let mut reports = Vec::new();
                start = common::thread_cpu_ns();
                for (e, f) in events.iter().zip(flags.iter_mut()) {
                    *f = u8::from(m.step(e, &mut reports).corner);
                }
                std::hint::black_box(&reports);
            }
            other => panic!("unknown detector {other}"),
        }
        ns.push((common::thread_cpu_ns() - start) / events.len().max(1) as f64);
    }
    ns.sort_by(f64::total_cmp);
    std::fs::write(&args[3], &flags).expect("flags file");
    let corners = flags.iter().filter(|&&f| f == 1).count();
    println!(
        "events {}\ncorners {corners}\nns_per_event_median {:.3}\nns_per_event_min {:.3}",
        events.len(),
        ns[ns.len() / 2],
        ns[0]
    );
    if let Some(c) = counts {
        // What became of the events (last repeat), on stderr: the timing scripts parse stdout.
        eprintln!("{c:?}");
    }
}
