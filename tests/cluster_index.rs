//! The clustering's grid search (`ProximitySearch::Grid`, the default) gives the same output as
//! the linear scan over every cluster (`ProximitySearch::Linear`, the direct reading of
//! Algorithm 3), event for event: same slot joined, same cluster ids, sizes, centroids, moving
//! averages (bit for bit), boxes and removals — so the seeded member draws run in the same order.
//! On random streams (proptest) and on the APM-attended events of synthetic IM episodes.

use evstream::event::{Event, SensorSize, TimeDelta, Timestamp};
use evstream::features::cluster::{ClusterParams, Clusterer, ProximitySearch};
use evstream::features::intrusion::IntrusionParams;
use evstream::filter::apm::Apm;
use evstream::sim::SceneParams;
use proptest::prelude::*;

/// What is observable about one live cluster: slot, id, size, centroid and moving average (as
/// bits), bounding box.
type ClusterState = (
    usize,
    u32,
    usize,
    (u64, u64),
    (u64, u64),
    (u16, u16, u16, u16),
);

/// Everything observable about the live clusters.
fn state(c: &Clusterer) -> Vec<ClusterState> {
    c.clusters()
        .map(|(slot, k)| {
            let (cx, cy) = k.centroid();
            let (mx, my) = k.moving_average();
            (
                slot,
                k.id(),
                k.len(),
                (cx.to_bits(), cy.to_bits()),
                (mx.to_bits(), my.to_bits()),
                k.bbox(),
            )
        })
        .collect()
}

/// Feeds `events` to both searches, comparing after every event (the full state every
/// `full_every` events and at the end); returns the number of clusters created.
fn same_output(params: ClusterParams, events: &[Event], full_every: usize) -> u64 {
    let mut grid = Clusterer::with_search(params, ProximitySearch::Grid).unwrap();
    let mut linear = Clusterer::with_search(params, ProximitySearch::Linear).unwrap();
    assert_eq!(grid.search(), ProximitySearch::Grid);
    for (k, e) in events.iter().enumerate() {
        let (a, b) = (grid.add(e), linear.add(e));
        assert_eq!(a, b, "slot of event {k} {e:?}");
        let (ca, cb) = (grid.get(a).unwrap(), linear.get(b).unwrap());
        assert_eq!(ca.id(), cb.id(), "event {k}");
        assert_eq!(ca.len(), cb.len(), "event {k}");
        assert_eq!(
            ca.moving_average().0.to_bits(),
            cb.moving_average().0.to_bits()
        );
        assert_eq!(grid.deaths(), linear.deaths(), "event {k}");
        if full_every > 0 && k % full_every == 0 {
            assert_eq!(state(&grid), state(&linear), "event {k}");
        }
    }
    assert_eq!(state(&grid), state(&linear));
    assert_eq!(grid.horizon(), linear.horizon());
    grid.deaths() + grid.clusters().count() as u64
}

/// A stream of `n` events: blobs wandering over an area of `span` pixels, plus scattered noise.
fn stream(seed: u64, n: usize, span: u16, blobs: usize) -> Vec<Event> {
    let mut rng = evstream::rng::SeededRng::new(seed);
    let mut centres: Vec<(f64, f64)> = (0..blobs.max(1))
        .map(|_| (rng.unit() * f64::from(span), rng.unit() * f64::from(span)))
        .collect();
    let mut t = 0i64;
    (0..n)
        .map(|_| {
            t += rng.below(50) as i64;
            let (x, y) = if rng.chance(0.2) {
                (
                    rng.below(u64::from(span)) as u16,
                    rng.below(u64::from(span)) as u16,
                )
            } else {
                let b = rng.below(centres.len() as u64) as usize;
                let c = &mut centres[b];
                c.0 = (c.0 + rng.unit() - 0.5).clamp(0.0, f64::from(span - 1));
                c.1 = (c.1 + rng.unit() - 0.5).clamp(0.0, f64::from(span - 1));
                let d = 6.0;
                (
                    (c.0 + (rng.unit() - 0.5) * d).clamp(0.0, f64::from(span - 1)) as u16,
                    (c.1 + (rng.unit() - 0.5) * d).clamp(0.0, f64::from(span - 1)) as u16,
                )
            };
            Event::new(Timestamp(t), x, y, rng.chance(0.5))
        })
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    #[test]
    fn grid_search_equals_the_linear_scan_on_random_streams(
        seed in any::<u64>(),
        buffer in 1usize..160,
        radius in 1u32..24,
        samples in 0usize..40,
        alpha in 0.0f64..=1.0,
        span in prop_oneof![Just(40u16), Just(200u16), Just(3000u16)],
        blobs in 1usize..6,
    ) {
        let params = ClusterParams { buffer, radius, samples, alpha, seed };
        let events = stream(seed ^ 0x5eed, 800, span, blobs);
        same_output(params, &events, 97);
    }

    /// Arbitrary coordinates over the whole u16 range (the grid grows to what it sees).
    #[test]
    fn grid_search_equals_the_linear_scan_on_arbitrary_events(
        xs in proptest::collection::vec((any::<u16>(), any::<u16>(), 0u8..4), 1..300),
        radius in 1u32..60,
    ) {
        let mut t = 0;
        let events: Vec<Event> = xs
            .iter()
            .map(|&(x, y, near)| {
                t += 1;
                // Mostly events near the previous ones, so that clusters form and merge.
                let (x, y) = if near > 0 { (x % 64, y % 64) } else { (x, y) };
                Event::new(Timestamp(t), x, y, true)
            })
            .collect();
        let params = ClusterParams { buffer: 50, radius, samples: 3, ..ClusterParams::default() };
        same_output(params, &events, 1);
    }
}

/// The default parameters with member sampling at work (clusters larger than κ).
#[test]
fn grid_search_equals_the_linear_scan_with_sampling() {
    let params = ClusterParams {
        buffer: 400,
        samples: 20,
        radius: 6,
        ..ClusterParams::default()
    };
    let events = stream(42, 8_000, 150, 3);
    let created = same_output(params, &events, 1000);
    assert!(created > 10, "{created}");
}

/// The IM pipeline's clustering input: the events the APM attends to, on synthetic episodes
/// with and without intruders, default IM parameters.
#[test]
fn grid_search_equals_the_linear_scan_on_synthetic_episodes() {
    for (seed, intruders) in [(1, 1), (2, 0), (4, 2)] {
        let ep = SceneParams {
            sensor: SensorSize::new(346, 260).unwrap(),
            duration: TimeDelta::from_millis(150),
            ..SceneParams::new(seed, intruders)
        }
        .generate();
        let params = IntrusionParams::default();
        let mut apm = Apm::new(ep.sensor, params.apm).unwrap();
        let attended: Vec<Event> = ep
            .events
            .iter()
            .filter(|e| apm.attend(e))
            .copied()
            .collect();
        assert!(attended.len() > 5_000, "seed {seed}: {}", attended.len());
        let created = same_output(params.cluster, &attended, 500);
        assert!(created > 100, "seed {seed}: {created}");
    }
}
