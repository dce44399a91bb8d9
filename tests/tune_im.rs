//! The Table 2 tunable: vector ↔ parameters ↔ `intrusion` spec, the cost J = 1 − Accuracy over
//! labelled episodes, loading the `sim scene` layout, and annealing it (few epochs, tiny
//! episodes) with results independent of the thread count.

use evstream::event::{SensorSize, TimeDelta};
use evstream::features::intrusion::{FlagsMismatch, IntrusionMonitor, IntrusionParams};
use evstream::features::intrusion_params;
use evstream::metrics::detection::{Confusion, evaluate};
use evstream::sim::SceneParams;
use evstream::spec::{Registry, parse};
use evstream::stage::run_to_end;
use evstream::tune::anneal::{AnnealParams, BatchCost, anneal_with};
use evstream::tune::episodes::{ImCost, LoadError, load_episodes};
use evstream::tune::im_params::{
    DEFAULT_DISTANCE, ImTunable, LabelledEpisode, TABLE2_LEN, average, confusion_over, cost_of,
    table2_space,
};
use proptest::prelude::*;
use std::sync::OnceLock;

fn tiny(seed: u64) -> LabelledEpisode {
    let p = SceneParams {
        sensor: SensorSize::new(80, 60).unwrap(),
        duration: TimeDelta::from_millis(500),
        intruder_height: 24.0,
        step: TimeDelta::from_micros(1000),
        ..SceneParams::episode(seed)
    };
    LabelledEpisode::from_scene(&format!("s{seed}"), p.generate())
}

/// Episodes 1..=3 (1 and 3 with an intruder), generated once for all tests.
fn shared() -> &'static [LabelledEpisode] {
    static EPISODES: OnceLock<Vec<LabelledEpisode>> = OnceLock::new();
    EPISODES.get_or_init(|| (1..=3).map(tiny).collect())
}

fn spec_params(spec: &str) -> IntrusionParams {
    let registry = Registry::standard();
    let parsed = parse(spec).unwrap();
    assert_eq!(parsed.stages.len(), 1);
    registry
        .read_params(&parsed.stages[0], intrusion_params)
        .unwrap()
}

#[test]
fn table2_space_is_the_papers() {
    let s = table2_space();
    assert_eq!(s.len(), TABLE2_LEN);
    let b: Vec<(f64, f64, bool)> = s.iter().map(|p| (p.lo, p.hi, p.integer)).collect();
    assert_eq!(
        b,
        [
            (50.0, 200.0, true),
            (0.0, 1.0, false),
            (5.0, 40.0, true),
            (50.0, 500.0, true),
            (1.0, 50.0, true),
            (20.0, 200.0, true),
            (0.0, 100.0, true),
        ]
    );
    // The defaults lie in the space.
    let d = ImTunable::vector(&IntrusionParams::default());
    assert!(d.iter().zip(&s).all(|(v, p)| *v >= p.lo && *v <= p.hi));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// The printed spec builds exactly the parameters of the vector.
    #[test]
    fn spec_round_trip(v in prop::collection::vec(-1.0f64..1.2, TABLE2_LEN)) {
        let space = table2_space();
        let x: Vec<f64> = v.iter().zip(&space).map(|(u, p)| p.lo + u * p.range()).collect();
        let t = ImTunable::default();
        let mut p = t.params(&x);
        // The spec names the report period the default's 0 stands for.
        p.period = TimeDelta::from_millis(100);
        prop_assert_eq!(spec_params(&t.spec(&x)), p);
        prop_assert!(IntrusionMonitor::new(SensorSize::DAVIS240, p).is_ok());
        let back = ImTunable::vector(&p);
        let projected: Vec<f64> = x.iter().zip(&space).map(|(u, q)| q.project(*u)).collect();
        prop_assert_eq!(back, projected);
    }

    /// With a base `track_travel`, the spec carries it too and still builds the parameters.
    #[test]
    fn spec_round_trip_with_track_travel(
        v in prop::collection::vec(0.0f64..1.0, TABLE2_LEN),
        travel in 0.0f64..20.0,
    ) {
        let space = table2_space();
        let x: Vec<f64> = v.iter().zip(&space).map(|(u, p)| p.lo + u * p.range()).collect();
        let mut base = IntrusionParams::default();
        base.centroid.track_travel = travel;
        let t = ImTunable { base };
        let mut p = t.params(&x);
        p.period = TimeDelta::from_millis(100);
        let spec = t.spec(&x);
        prop_assert_eq!(spec.contains("track_travel"), travel != 0.0);
        prop_assert_eq!(spec_params(&spec), p);
    }

    /// With other fixed parameters in the base, the spec carries every one that differs from
    /// the default and still builds exactly the parameters.
    #[test]
    fn spec_round_trip_with_a_base(
        v in prop::collection::vec(0.0f64..1.0, TABLE2_LEN),
        threshold in 0.0f64..20.0,
        min_tracks in 0usize..4,
        margin in 0.0f64..10.0,
        kappa in 1usize..20,
        max_age_ms in 0i64..1000,
    ) {
        let space = table2_space();
        let x: Vec<f64> = v.iter().zip(&space).map(|(u, p)| p.lo + u * p.range()).collect();
        let mut base = IntrusionParams::default();
        base.corners.threshold = threshold;
        base.centroid.min_tracks = min_tracks;
        base.centroid.margin = margin;
        base.cluster.samples = kappa;
        base.centroid.max_age = TimeDelta::from_millis(max_age_ms);
        let t = ImTunable { base };
        let mut p = t.params(&x);
        p.period = TimeDelta::from_millis(100);
        let spec = t.spec(&x);
        prop_assert_eq!(spec_params(&spec), p);
        prop_assert_eq!(spec.contains("min_tracks="), min_tracks != 1);
    }
}

#[test]
fn the_cost_is_one_minus_accuracy_over_the_episodes() {
    let episodes = shared();
    let p = IntrusionParams::default();
    let mut by_hand = Confusion::default();
    for e in episodes {
        let mut im = IntrusionMonitor::new(e.sensor, p).unwrap();
        let reports = run_to_end(&mut im, &e.events);
        by_hand += evaluate(&e.labels, &reports, DEFAULT_DISTANCE);
    }
    assert!(by_hand.tp + by_hand.fp + by_hand.tn + by_hand.fn_ >= 15);
    assert_eq!(confusion_over(episodes, p, DEFAULT_DISTANCE), Some(by_hand));
    let v = ImTunable::vector(&p);
    for threads in [1, 3] {
        for cost in [
            ImCost::new(episodes, ImTunable::default(), DEFAULT_DISTANCE, threads),
            ImCost::without_cache(episodes, ImTunable::default(), DEFAULT_DISTANCE, threads),
        ] {
            assert_eq!(
                cost.confusions(std::slice::from_ref(&v)),
                vec![Some(by_hand)]
            );
        }
    }
    let j = cost_of(&by_hand);
    assert_eq!(j, 1.0 - by_hand.accuracy().unwrap());
    assert_eq!(cost_of(&Confusion::default()), 1.0);
}

/// Table 2 vectors at the low corner and the middle of the space, one in between, and the
/// defaults (the high corner, r = 50 and n^C = 200, is slow in a debug build).
fn probe_vectors() -> Vec<Vec<f64>> {
    let space = table2_space();
    let at = |u: f64| -> Vec<f64> { space.iter().map(|p| p.lo + u * p.range()).collect() };
    vec![
        ImTunable::vector(&IntrusionParams::default()),
        at(0.0),
        at(0.5),
        vec![120.0, 0.62, 17.0, 90.0, 4.0, 160.0, 12.0],
    ]
}

/// The corner cache is exact: for every probe vector (with the moving-corners test on, so that
/// the feature tracks' travel matters too), the reports replayed from the corner flags are the
/// reports of the whole pipeline, and the cached cost gives the same confusion counts (hence
/// the same J) as the uncached one.
#[test]
fn the_corner_cache_gives_the_costs_of_the_whole_pipeline() {
    let episodes = &shared()[..2];
    let mut base = IntrusionParams::default();
    base.centroid.track_travel = 3.0;
    let tunable = ImTunable { base };
    let flags: Vec<_> = episodes
        .iter()
        .map(|e| e.corner_flags(base.corners).unwrap())
        .collect();
    let candidates = probe_vectors();
    let mut by_reports = Vec::new();
    for v in &candidates {
        let p = tunable.params(v);
        let mut total = Confusion::default();
        for (e, f) in episodes.iter().zip(&flags) {
            let full = e.reports(p).unwrap();
            assert_eq!(
                e.reports_with(p, Some(f)).as_ref(),
                Some(&full),
                "{v:?} on {}",
                e.name
            );
            total += evaluate(&e.labels, &full, DEFAULT_DISTANCE);
        }
        by_reports.push(Some(total));
    }
    let cached = ImCost::new(episodes, tunable, DEFAULT_DISTANCE, 2);
    let plain = ImCost::without_cache(episodes, tunable, DEFAULT_DISTANCE, 2);
    assert!(cached.is_cached() && !plain.is_cached());
    let a = cached.confusions(&candidates);
    assert_eq!(a, by_reports);
    assert_eq!(a, plain.confusions(&candidates));
    // Not a trivial agreement: the probes do not all score the same.
    let js: Vec<f64> = a.iter().map(|c| cost_of(&c.unwrap())).collect();
    assert!(js.iter().any(|j| *j != js[0]), "{js:?}");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(4))]

    /// The same on random vectors of the space: the cached J is the uncached J.
    #[test]
    fn the_cached_cost_is_the_uncached_cost(
        v in prop::collection::vec(0.0f64..=1.0, TABLE2_LEN),
    ) {
        let episodes = &shared()[..1];
        let space = table2_space();
        let x: Vec<f64> = v.iter().zip(&space).map(|(u, p)| p.lo + u * p.range()).collect();
        let t = ImTunable::default();
        let mut a = [0.0];
        let mut b = [0.0];
        ImCost::new(episodes, t, DEFAULT_DISTANCE, 1).costs(std::slice::from_ref(&x), &mut a);
        ImCost::without_cache(episodes, t, DEFAULT_DISTANCE, 1)
            .costs(std::slice::from_ref(&x), &mut b);
        prop_assert_eq!(a, b);
    }
}

/// Flags are only replayed where they belong: other corner parameters, another stream or a
/// monitor that has seen events already are refused (and the episode then runs the whole
/// pipeline); the flags count the corners the monitor counts.
#[test]
fn corner_flags_that_do_not_fit_are_refused() {
    let e = &shared()[0];
    let p = IntrusionParams::default();
    let flags = e.corner_flags(p.corners).unwrap();
    let mut im = IntrusionMonitor::new(e.sensor, p).unwrap();
    let full = run_to_end(&mut im, &e.events);
    assert_eq!(flags.corners() as u64, im.counts().corners);
    assert!(flags.corners() > 0);
    assert_eq!(flags.len(), e.events.len());
    // A monitor that has run already.
    let mut out = Vec::new();
    assert_eq!(
        im.process_with_corners(&e.events, &flags, &mut out),
        Err(FlagsMismatch)
    );
    assert!(out.is_empty());
    // Another stream (one event short).
    let mut fresh = IntrusionMonitor::new(e.sensor, p).unwrap();
    let short = &e.events[..e.events.len() - 1];
    assert!(fresh.process_with_corners(short, &flags, &mut out).is_err());
    assert_eq!(fresh.counts().events, 0);
    // Other corner parameters: refused by the monitor, and `reports_with` runs FA-Harris.
    let mut q = p;
    q.corners.threshold = 2.0;
    let mut other = IntrusionMonitor::new(e.sensor, q).unwrap();
    assert!(
        other
            .process_with_corners(&e.events, &flags, &mut out)
            .is_err()
    );
    assert_eq!(e.reports_with(q, Some(&flags)), e.reports(q));
    let lower = e.corner_flags(q.corners).unwrap();
    assert!(lower.corners() > flags.corners());
    // And the fitting flags replay the full run.
    assert_eq!(e.reports_with(p, Some(&flags)).unwrap(), full);
}

#[test]
fn annealing_the_im_is_independent_of_threads_and_never_worse_than_its_start() {
    let episodes = &shared()[..2];
    let settings = AnnealParams {
        epochs: 3,
        candidates: 2,
        seed: 11,
        ..AnnealParams::default()
    };
    let start = ImTunable::vector(&IntrusionParams::default());
    let run = |threads| {
        let mut cost = ImCost::new(episodes, ImTunable::default(), DEFAULT_DISTANCE, threads);
        anneal_with(&table2_space(), &settings, Some(&start), &mut cost).unwrap()
    };
    let a = run(1);
    let b = run(2);
    assert_eq!(a, b);
    assert!(a.best_cost <= a.start_cost);
    let again = confusion_over(
        episodes,
        ImTunable::default().params(&a.best),
        DEFAULT_DISTANCE,
    )
    .unwrap();
    assert_eq!(cost_of(&again), a.best_cost);
}

#[test]
fn averaging_rounds_integers() {
    let a = vec![50.0, 0.2, 5.0, 50.0, 1.0, 20.0, 0.0];
    let b = vec![51.0, 0.5, 6.0, 100.0, 2.0, 21.0, 1.0];
    assert_eq!(
        average(&[a, b]),
        vec![51.0, 0.35, 6.0, 75.0, 2.0, 21.0, 1.0]
    );
}

#[test]
fn loading_the_sim_scene_layout() {
    let root = std::env::temp_dir().join(format!("evstream-tune-im-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).unwrap();
    assert!(matches!(
        load_episodes(&root, None),
        Err(LoadError::NoEpisodes(_))
    ));
    let mut expected = Vec::new();
    for seed in [2u64, 1] {
        let e = shared()[seed as usize - 1].clone();
        let dir = root.join(format!("ep{seed}"));
        std::fs::create_dir_all(&dir).unwrap();
        let mut text = String::new();
        for ev in &e.events {
            text.push_str(&format!(
                "{} {} {} {}\n",
                ev.t,
                ev.x,
                ev.y,
                u8::from(ev.polarity)
            ));
        }
        std::fs::write(dir.join("events.txt"), text).unwrap();
        let labels: String = e.labels.iter().map(|d| format!("{d}\n")).collect();
        std::fs::write(dir.join("labels.txt"), &labels).unwrap();
        // Labels are written with one decimal.
        let mut e = e;
        e.labels = evstream::metrics::detection::parse_detections(&labels).unwrap();
        expected.push(e);
    }
    std::fs::write(root.join("README"), "not an episode").unwrap();
    let loaded = load_episodes(&root, Some(SensorSize::new(80, 60).unwrap())).unwrap();
    assert_eq!(loaded.len(), 2);
    assert_eq!(loaded[0].name, "ep1");
    assert_eq!(loaded[0].events, expected[1].events);
    assert_eq!(loaded[0].labels, expected[1].labels);
    assert_eq!(loaded[1].events, expected[0].events);
    // Without a sensor: the smallest holding the events.
    let bounded = load_episodes(&root, None).unwrap();
    let mx = expected[1].events.iter().map(|e| e.x).max().unwrap();
    assert_eq!(bounded[0].sensor.width(), mx + 1);
    // A malformed label line is an error naming the file and line.
    std::fs::write(root.join("ep1").join("labels.txt"), "0.1 none\n0.2 oops\n").unwrap();
    let err = load_episodes(&root, None).unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("labels.txt") && msg.contains("line 2"),
        "{msg}"
    );
    std::fs::remove_file(root.join("ep1").join("labels.txt")).unwrap();
    assert!(matches!(load_episodes(&root, None), Err(LoadError::Io(..))));
    let _ = std::fs::remove_dir_all(&root);
}

/// `track_travel` only removes intruders from a report (it filters the decision, not the
/// clustering or the centroid tracks): at every report time the intruders reported with a
/// larger threshold are among those reported with a smaller one (0, the default, first).
#[test]
fn track_travel_reports_a_subset_of_the_papers_decision() {
    let by_time = |reports: &[evstream::metrics::detection::Detection]| {
        let mut m: std::collections::BTreeMap<i64, Vec<u32>> = Default::default();
        for d in reports {
            let e = m.entry(d.t.0).or_default();
            if let Some(i) = d.intruder {
                e.push(i.track_id);
            }
        }
        m
    };
    let mut removed = 0;
    // Episodes 1 (an intruder) and 2 (none); two thresholds keep the debug build quick.
    for e in &shared()[..2] {
        let base = e.reports(IntrusionParams::default()).unwrap();
        let mut previous = by_time(&base);
        for travel in [3.0, 20.0] {
            let mut p = IntrusionParams::default();
            p.centroid.track_travel = travel;
            let now = by_time(&e.reports(p).unwrap());
            assert_eq!(
                now.keys().collect::<Vec<_>>(),
                previous.keys().collect::<Vec<_>>()
            );
            for (t, ids) in &now {
                assert!(
                    ids.iter().all(|id| previous[t].contains(id)),
                    "{} at {t}",
                    e.name
                );
                removed += previous[t].len() - ids.len();
            }
            previous = now;
        }
    }
    // The test is not vacuous: some report lost an intruder to the motion test.
    assert!(removed > 0);
}

#[test]
fn track_travel_is_a_spec_parameter_and_a_negative_one_is_an_error() {
    assert_eq!(
        spec_params("intrusion(track_travel=3.5)")
            .centroid
            .track_travel,
        3.5
    );
    assert_eq!(spec_params("intrusion").centroid.track_travel, 0.0);
    let err = evstream::features::intrusion::IntrusionMonitor::new(
        SensorSize::new(80, 60).unwrap(),
        spec_params("intrusion(track_travel=-1)"),
    )
    .unwrap_err();
    assert!(err.to_string().contains("track_travel"), "{err}");
}

/// The intruders of each report time, by centroid-track id.
fn ids_by_time(
    reports: &[evstream::metrics::detection::Detection],
) -> std::collections::BTreeMap<i64, Vec<u32>> {
    let mut m: std::collections::BTreeMap<i64, Vec<u32>> = Default::default();
    for d in reports {
        let e = m.entry(d.t.0).or_default();
        if let Some(i) = d.intruder {
            e.push(i.track_id);
        }
    }
    m
}

/// Identity persistence (`hold_us`) only adds intruders to a report (it widens the decision,
/// not the clustering or the centroid tracks): at every report time the intruders reported
/// without it are among those reported with it, and every added one is a track that an
/// earlier report of the episode named.
#[test]
fn a_hold_reports_a_superset_of_the_decision_without_it() {
    let mut added = 0;
    // Episodes 3 (an intruder: with the motion test its corner support comes and goes, which
    // is what the hold bridges) and 2 (none).
    for (e, travel) in [(2, 3.0), (2, 10.0), (1, 3.0)] {
        let e = &shared()[e];
        let mut p = IntrusionParams::default();
        p.centroid.track_travel = travel;
        let without = ids_by_time(&e.reports(p).unwrap());
        p.centroid.hold = TimeDelta::from_millis(300);
        let with = ids_by_time(&e.reports(p).unwrap());
        assert_eq!(
            with.keys().collect::<Vec<_>>(),
            without.keys().collect::<Vec<_>>()
        );
        let mut seen: std::collections::BTreeSet<u32> = Default::default();
        for (t, ids) in &with {
            assert!(
                without[t].iter().all(|id| ids.contains(id)),
                "{} at {t}",
                e.name
            );
            for id in ids.iter().filter(|id| !without[t].contains(id)) {
                assert!(seen.contains(id), "{} at {t}: {id} never confirmed", e.name);
                added += 1;
            }
            seen.extend(without[t].iter().copied());
        }
    }
    // Not vacuous: some report kept a confirmed intruder the corner condition lost.
    assert!(added > 0);
}

/// The corner cache replays the hold exactly too, and the tuned spec carries `hold_us`.
#[test]
fn the_corner_cache_and_the_spec_carry_the_hold() {
    let e = &shared()[0];
    let mut base = IntrusionParams::default();
    base.centroid.track_travel = 3.0;
    base.centroid.hold = TimeDelta::from_millis(200);
    let flags = e.corner_flags(base.corners).unwrap();
    let tunable = ImTunable { base };
    for v in probe_vectors() {
        let p = tunable.params(&v);
        assert_eq!(
            e.reports_with(p, Some(&flags)),
            Some(e.reports(p).unwrap()),
            "{v:?}"
        );
        let spec = tunable.spec(&v);
        assert!(spec.contains(", hold_us=200000"), "{spec}");
        let mut q = p;
        q.period = TimeDelta::from_millis(100);
        assert_eq!(spec_params(&spec), q);
    }
}

#[test]
fn hold_is_a_spec_parameter_and_a_negative_one_is_an_error() {
    assert_eq!(
        spec_params("intrusion(hold_us=250000)").centroid.hold,
        TimeDelta::from_millis(250)
    );
    assert_eq!(spec_params("intrusion").centroid.hold, TimeDelta::ZERO);
    let err = IntrusionMonitor::new(
        SensorSize::new(80, 60).unwrap(),
        spec_params("intrusion(hold_us=-1)"),
    )
    .unwrap_err();
    assert!(err.to_string().contains("hold_us"), "{err}");
}
