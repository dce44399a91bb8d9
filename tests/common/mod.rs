//! Inputs shared by the integration tests: the bundled recordings and synthetic streams, and
//! the helpers of the command-line tests.

#![allow(dead_code)]

use evstream::event::{Event, SensorSize, TimeDelta};
use evstream::filter::baf::{BackgroundActivity, BafParams};
use evstream::io::ecd::EcdReader;
use evstream::sim::MovingEdges;

/// Names of the bundled ECD slices in `data/ecd/`.
pub const SLICES: [&str; 4] = [
    "boxes_rotation",
    "dynamic_rotation",
    "poster_rotation",
    "shapes_rotation",
];

/// Path of a bundled slice's events.
pub fn slice_path(name: &str) -> String {
    format!("{}/data/ecd/{name}/events.txt", env!("CARGO_MANIFEST_DIR"))
}

/// The events of a bundled slice.
pub fn slice(name: &str) -> Vec<Event> {
    EcdReader::open(slice_path(name))
        .unwrap()
        .flat_map(Result::unwrap)
        .collect()
}

/// A small moving-edges stream on an unusual sensor.
pub fn edges(w: u16, h: u16, ms: i64, seed: u64) -> (SensorSize, Vec<Event>) {
    let sensor = SensorSize::new(w, h).unwrap();
    (
        sensor,
        MovingEdges::new(sensor, TimeDelta::from_millis(ms), seed).generate(),
    )
}

/// A background-activity filter with a window of `window` µs.
pub fn baf(sensor: SensorSize, window: i64) -> BackgroundActivity {
    BackgroundActivity::new(
        sensor,
        BafParams {
            window: TimeDelta(window),
        },
    )
    .unwrap()
}

/// Runs this build's `evstream` binary with `args` and waits for it.
pub fn evstream(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_evstream"))
        .args(args)
        .output()
        .expect("the binary runs")
}

/// The binary's standard error as text.
pub fn stderr(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A per-process temporary folder for the test binary `tag` (created), so that test binaries
/// running at the same time never share files.
pub fn tmp_dir(tag: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("evstream-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Events from arbitrary `(t, x, y, polarity)` tuples: unsorted, possibly off the sensor.
pub fn raw_events(raw: &[(i64, u16, u16, bool)]) -> Vec<Event> {
    raw.iter()
        .map(|&(t, x, y, p)| Event::new(evstream::event::Timestamp(t), x, y, p))
        .collect()
}

/// The bad-input property every filter keeps: unsorted and off-sensor input never panics,
/// `outside_sensor` counts exactly the events off `sensor`, the stats are conserved, and no
/// event off the sensor leaves.
pub fn check_off_sensor_input<S>(
    mut f: S,
    outside_sensor: impl Fn(&S) -> u64,
    sensor: SensorSize,
    events: &[Event],
) -> Result<(), proptest::test_runner::TestCaseError>
where
    S: evstream::stage::Stage<In = Event, Out = Event>,
{
    let out = evstream::stage::run_to_end(&mut f, events);
    let outside = events.iter().filter(|e| !sensor.contains(e.x, e.y)).count() as u64;
    proptest::prop_assert_eq!(outside_sensor(&f), outside);
    proptest::prop_assert!(f.stats().is_conserved());
    proptest::prop_assert!(out.iter().all(|e| sensor.contains(e.x, e.y)));
    Ok(())
}
