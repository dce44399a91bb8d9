//! Thread CPU time per event of the Attention Priority Map at `l = 5, 7, 15, 40` and of BAF, on
//! the stream of `benches/attention.rs` (the bundled ECD shapes_rotation slice repeated with
//! shifted timestamps to 5 M events, and boxes_rotation at `l = 7`), the stages interleaved
//! repeat by repeat so that they share the machine's load. Thread CPU time
//! (`clock_gettime(CLOCK_THREAD_CPUTIME_ID)`) rather than wall time: on a shared machine wall
//! time mostly measures how often the thread was descheduled (cache and memory contention still
//! count). Events go through `Stage::process` in packets of 4096, a fresh stage per repeat.
//!
//! ```text
//! cargo run --release --example apm_cpu_time [-- REPEATS [ONLY]]
//! ```
//!
//! `ONLY` keeps the cases whose name contains it (e.g. `l=7`, for a profiler). Prints, per stage, the median ns/event, M events/s of CPU time, the fraction passed and (APM)
//! how many decisions needed the maximum recomputed (`Apm::rescans`).

mod common;

use evstream::event::{Event, SensorSize, TimeDelta};
use evstream::filter::apm::{Apm, ApmParams};
use evstream::filter::baf::{BackgroundActivity, BafParams};
use evstream::io::ecd::EcdReader;
use evstream::stage::Stage;

const PACKET: usize = 4096;

/// A bundled ECD slice repeated (copy k shifted by k · (span + 1 ms)) to ≥ 5 M events, as
/// `benches/common::repeated` builds it.
fn stream(name: &str) -> Vec<Event> {
    let path = format!("{}/data/ecd/{name}/events.txt", env!("CARGO_MANIFEST_DIR"));
    let base: Vec<Event> = EcdReader::open(&path)
        .unwrap_or_else(|e| panic!("{path}: {e}"))
        .flat_map(|p| p.unwrap_or_else(|e| panic!("{path}: {e}")))
        .collect();
    let span = base.last().unwrap().t - base[0].t + TimeDelta::from_millis(1);
    let copies = 5_000_000usize.div_ceil(base.len());
    (0..copies as i64)
        .flat_map(|k| {
            base.iter().map(move |e| Event {
                t: e.t + span * k,
                ..*e
            })
        })
        .collect()
}

/// Runs `stage` over `events` in packets; returns (ns/event, events passed).
fn time<S: Stage<In = Event, Out = Event>>(
    stage: &mut S,
    events: &[Event],
    out: &mut Vec<Event>,
) -> (f64, usize) {
    out.clear();
    let start = common::thread_cpu_ns();
    for packet in events.chunks(PACKET) {
        stage.process(packet, out);
    }
    let ns = common::thread_cpu_ns() - start;
    (ns / events.len() as f64, out.len())
}

fn main() {
    let repeats: usize = std::env::args()
        .nth(1)
        .map_or(5, |r| r.parse().expect("REPEATS"));
    let sensor = SensorSize::DAVIS240;
    let shapes = stream("shapes_rotation");
    let boxes = stream("boxes_rotation");
    let cases: Vec<(String, &[Event], Option<u16>)> = [5u16, 7, 15, 40]
        .iter()
        .map(|&l| (format!("apm shapes l={l}"), &shapes[..], Some(l)))
        .chain([
            ("apm boxes l=7".to_string(), &boxes[..], Some(7)),
            ("baf shapes".to_string(), &shapes[..], None),
        ])
        .filter(|(name, _, _)| {
            std::env::args()
                .nth(2)
                .is_none_or(|only| name.contains(&only))
        })
        .collect();
    let mut ns = vec![Vec::new(); cases.len()];
    let mut info = vec![(0usize, 0u64, 0usize); cases.len()];
    let mut out = Vec::with_capacity(shapes.len().max(boxes.len()));
    for _ in 0..repeats.max(1) {
        for (i, (_, events, l)) in cases.iter().enumerate() {
            let (t, kept, rescans) = match l {
                Some(l) => {
                    let params = ApmParams {
                        l: *l,
                        ..ApmParams::default()
                    };
                    let mut a = Apm::new(sensor, params).unwrap();
                    let (t, kept) = time(&mut a, events, &mut out);
                    (t, kept, a.rescans())
                }
                None => {
                    let mut f = BackgroundActivity::new(sensor, BafParams::default()).unwrap();
                    let (t, kept) = time(&mut f, events, &mut out);
                    (t, kept, 0)
                }
            };
            ns[i].push(t);
            info[i] = (kept, rescans, events.len());
        }
    }
    println!("stage\tns_per_event_median\tM_ev_per_s_cpu\tpassed\trescans");
    for ((name, _, _), (mut t, (kept, rescans, n))) in cases.iter().zip(ns.into_iter().zip(info)) {
        t.sort_by(f64::total_cmp);
        let median = t[t.len() / 2];
        println!(
            "{name}\t{median:.2}\t{:.2}\t{:.2}%\t{:.2}%",
            1e3 / median,
            100.0 * kept as f64 / n as f64,
            100.0 * rescans as f64 / n as f64,
        );
    }
}
