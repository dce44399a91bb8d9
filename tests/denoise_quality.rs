//! The denoisers judged end to end on labelled noise (sim::noise → filter → metrics::denoise):
//! sanity bounds with wide margins, not tuned figures — the evaluation itself is
//! `examples/denoise_eval.rs`.

use evstream::event::{Event, SensorSize, TimeDelta, Timestamp};
use evstream::filter::baf::{BackgroundActivity, BafParams};
use evstream::filter::femf8n::{Femf8n, Femf8nParams};
use evstream::filter::hot_pixel::{HotPixel, HotPixelParams};
use evstream::filter::knoise::{KNoise, KNoiseParams};
use evstream::filter::refractory::{Refractory, RefractoryParams};
use evstream::filter::stcf::{Stcf, StcfParams};
use evstream::metrics::denoise::{DenoiseCounts, auc, score};
use evstream::sim::{MovingEdges, noise};
use evstream::stage::{Stage, run_to_end};

fn scene(hz: f64, seed: u64) -> (SensorSize, Vec<noise::Labelled>) {
    let sensor = SensorSize::new(128, 96).unwrap();
    let duration = TimeDelta::from_millis(300);
    let mut edges = MovingEdges::new(sensor, duration, seed);
    edges.speed = 200.0;
    let signal = edges.generate();
    let noisy = noise::add_background_activity(&signal, sensor, hz, Timestamp(0), duration, seed);
    (sensor, noisy)
}

fn judge<S: Stage<In = Event, Out = Event>>(
    mut stage: S,
    labelled: &[noise::Labelled],
) -> DenoiseCounts {
    let events: Vec<Event> = labelled.iter().map(|l| l.event).collect();
    let out = run_to_end(&mut stage, &events);
    score(labelled.iter().map(|l| (l.event, l.noise)), &out).unwrap()
}

#[test]
fn neighbourhood_filters_separate_signal_from_background_activity() {
    let (sensor, labelled) = scene(5.0, 1);
    let results = [
        (
            "baf",
            judge(
                BackgroundActivity::new(sensor, BafParams::default()).unwrap(),
                &labelled,
            ),
        ),
        (
            "stcf",
            judge(Stcf::new(sensor, StcfParams::default()).unwrap(), &labelled),
        ),
        (
            "knoise",
            judge(
                KNoise::new(sensor, KNoiseParams::default()).unwrap(),
                &labelled,
            ),
        ),
        (
            "femf8n",
            judge(
                Femf8n::new(sensor, Femf8nParams::default()).unwrap(),
                &labelled,
            ),
        ),
    ];
    for (name, c) in results {
        assert!(c.signal_in > 10_000 && c.noise_in > 10_000, "{name}: {c:?}");
        // FEMF-8N needs neighbours active in two adjacent 10 ms windows, which a thin edge
        // crossing a pixel in one burst rarely gives: it keeps far less signal here (see the
        // evaluation), but what it keeps is still much cleaner than its input.
        let margin = if name == "femf8n" { 0.1 } else { 0.3 };
        assert!(
            c.signal_ratio() > c.noise_ratio() + margin,
            "{name}: SR {} NR {}",
            c.signal_ratio(),
            c.noise_ratio()
        );
        assert!(c.snr_db() > c.input_snr_db() + 3.0, "{name}: {c:?}");
    }
}

#[test]
fn a_refractory_filter_leaves_background_activity_alone_and_thins_bursts() {
    let (sensor, labelled) = scene(5.0, 2);
    let c = judge(
        Refractory::new(sensor, RefractoryParams::default()).unwrap(),
        &labelled,
    );
    assert!(c.noise_ratio() > 0.98, "{c:?}");
    // The edges' bursts (events 300 µs apart) are thinned by a 500 µs period.
    let p = RefractoryParams {
        period: TimeDelta(500),
    };
    let c = judge(Refractory::new(sensor, p).unwrap(), &labelled);
    assert!(c.signal_ratio() < 0.9 && c.noise_ratio() > 0.98, "{c:?}");
}

#[test]
fn the_hot_pixel_filter_removes_injected_hot_pixels_and_nothing_else() {
    let (sensor, labelled) = scene(1.0, 3);
    let hot = noise::add_hot_pixels(
        &labelled,
        sensor,
        20,
        2000.0,
        Timestamp(0),
        TimeDelta::from_millis(300),
        3,
    );
    let p = HotPixelParams {
        calibration: TimeDelta::from_millis(100),
        min_count: 100,
        ..HotPixelParams::default()
    };
    let events: Vec<Event> = hot.stream.iter().map(|l| l.event).collect();
    let mut f = HotPixel::new(sensor, p).unwrap();
    let out = run_to_end(&mut f, &events);
    let c = score(hot.stream.iter().map(|l| (l.event, l.noise)), &out).unwrap();
    let mut found: Vec<(u16, u16)> = f.hot_pixels().collect();
    let mut injected = hot.pixels.clone();
    found.sort_unstable();
    injected.sort_unstable();
    assert_eq!(found, injected);
    // Masking a pixel removes all its events: the only signal lost is on hot pixels.
    let signal_on_hot = labelled
        .iter()
        .filter(|l| l.event.t.0 > 100_000 && injected.contains(&(l.event.x, l.event.y)))
        .count() as u64;
    assert!(c.signal_in - c.signal_out <= signal_on_hot, "{c:?}");
    // About a third of the hot pixels' events come during calibration and pass.
    let hot_events = (hot.stream.len() - labelled.len()) as u64;
    let removed = c.noise_in - c.noise_out;
    assert!(
        removed as f64 > 0.6 * hot_events as f64,
        "{removed} of {hot_events}"
    );
}

#[test]
fn a_window_sweep_traces_a_useful_roc_curve() {
    let (sensor, labelled) = scene(5.0, 4);
    let sweep = [200, 500, 1000, 2000, 5000, 10_000, 50_000];
    let baf: Vec<_> = sweep
        .iter()
        .map(|&w| {
            let p = BafParams {
                window: TimeDelta(w),
            };
            judge(BackgroundActivity::new(sensor, p).unwrap(), &labelled).roc_point(w as f64)
        })
        .collect();
    // Longer windows keep more of both.
    assert!(
        baf.windows(2)
            .all(|p| p[0].signal_ratio <= p[1].signal_ratio)
    );
    assert!(baf.windows(2).all(|p| p[0].noise_ratio <= p[1].noise_ratio));
    assert!(auc(&baf) > 0.8, "{}", auc(&baf));
}
