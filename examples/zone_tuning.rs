//! Zone-dependent versus zone-independent tuning (paper 002 §VI-A, §VI-B) on synthetic zones.
//!
//! Each "zone" is a family of `sim::scene` episodes with its own scene statistics — camera
//! vibration (background event density), contrast threshold, background-activity noise
//! (clutter) and intruder size (camera distance). Per zone, `TRAIN` episodes are used for tuning
//! and `TEST` other episodes (different seeds, never seen by any tuning) for the figures. Odd
//! seeds hold one intruder, even seeds none.
//!
//! Parameter sets compared on the held-out episodes of every zone:
//!
//! - **defaults**: `IntrusionParams::default()` (issue 8's hand-set values) with `TRAVEL`;
//! - **per-zone**: annealed on that zone's training episodes only (§VI-A, zone-dependent);
//! - **all-zones**: one set annealed on the training episodes of every zone (§VI-B,
//!   zone-independent; the paper draws a random subset of sequences per epoch, here every
//!   epoch sees all of them);
//! - **averaged**: the mean of the per-zone sets, integers rounded (§VI-B, "parameter set
//!   averaging").
//!
//! Annealing: Table 2 space, `Υ_0 = 1.0`, `η = 0.955` for 150 epochs (for `N` epochs by default
//! `η = 0.955^(150/N)`, which ends at the same temperature), `σ = 0.35`, one candidate per epoch, J =
//! 1 − Accuracy (Eq. 2), true positive within 15 px (the CLI's 30 px on 346×260, scaled to the 160×120 sensor).
//!
//! `TRAVEL` is the IM's `track_travel` (pixels a feature track must have moved to count for the
//! intruder decision, `features::centroid`), a fixed, untuned setting of every set compared here
//! (like the paper's fixed `κ`, `ν`, `d`, `α`); default 0, the paper's decision. `ETA` `auto` (the
//! default) is the η above.
//!
//! `CACHE` `on` (the default) computes each episode's FA-Harris corner flags once and replays
//! them for every candidate (`ImCost::new`; FA-Harris has no Table 2 parameter), `off` runs the
//! whole pipeline per candidate (`ImCost::without_cache`): the same figures, for timing the
//! cache (the tuning times printed per zone: wall time and the calling thread's CPU time, which
//! is all of the tuning's CPU time with `THREADS=1`).
//!
//! ```sh
//! cargo run --release --example zone_tuning -- [EPOCHS=150] [TRAIN=4] [TEST=6] [START=random|defaults] [SEED=1] [THREADS=0] [ETA=auto] [TRAVEL=0] [CACHE=on|off]
//! ```

use std::time::Instant;

mod common;

use evstream::event::{SensorSize, TimeDelta};
use evstream::features::intrusion::IntrusionParams;
use evstream::metrics::detection::Confusion;
use evstream::sim::SceneParams;
use evstream::tune::anneal::{AnnealParams, anneal_with};
use evstream::tune::episodes::ImCost;
use evstream::tune::im_params::{
    ImTunable, LabelledEpisode, average, confusion_over, table2_space,
};
use evstream::tune::parallel::par_map;

/// A zone: a name and how its episodes differ from `SceneParams::new`.
struct Zone {
    name: &'static str,
    vibration_px: f64,
    vibration_hz: f64,
    contrast: f64,
    noise_hz: f64,
    intruder_height: f64,
}

const ZONES: [Zone; 5] = [
    Zone {
        name: "calm, close",
        vibration_px: 0.4,
        vibration_hz: 7.0,
        contrast: 0.25,
        noise_hz: 0.1,
        intruder_height: 36.0,
    },
    Zone {
        name: "nominal",
        vibration_px: 0.8,
        vibration_hz: 9.0,
        contrast: 0.2,
        noise_hz: 0.3,
        intruder_height: 30.0,
    },
    Zone {
        name: "shaky, dense",
        vibration_px: 1.1,
        vibration_hz: 12.0,
        contrast: 0.17,
        noise_hz: 0.3,
        intruder_height: 30.0,
    },
    Zone {
        name: "far intruders",
        vibration_px: 0.8,
        vibration_hz: 9.0,
        contrast: 0.2,
        noise_hz: 0.3,
        intruder_height: 16.0,
    },
    Zone {
        name: "noisy",
        vibration_px: 0.6,
        vibration_hz: 9.0,
        contrast: 0.2,
        noise_hz: 3.0,
        intruder_height: 30.0,
    },
];

// A small sensor keeps 150 epochs affordable on a shared 2-core machine.
const SENSOR: SensorSize = match SensorSize::new(160, 120) {
    Some(s) => s,
    None => panic!(),
};
/// Centroid distance of a true positive: the CLI's 30 px on 346×260, scaled to this sensor.
const DISTANCE: f64 = 15.0;
/// Episode length (12 report windows of 100 ms).
const DURATION_MS: i64 = 1200;

fn episode(zone: &Zone, seed: u64) -> LabelledEpisode {
    let p = SceneParams {
        sensor: SENSOR,
        duration: TimeDelta::from_millis(DURATION_MS),
        vibration_px: zone.vibration_px,
        vibration_hz: zone.vibration_hz,
        contrast: zone.contrast,
        noise_hz: zone.noise_hz,
        intruder_height: zone.intruder_height,
        ..SceneParams::episode(seed)
    };
    LabelledEpisode::from_scene(&format!("seed{seed}"), p.generate())
}

fn pct(v: Option<f64>) -> String {
    v.map_or_else(|| "  n/a".into(), |v| format!("{:5.1}", 100.0 * v))
}

fn row(c: &Confusion) -> String {
    format!(
        "{} {} {} {}",
        pct(c.accuracy()),
        pct(c.precision()),
        pct(c.tpr()),
        pct(c.fpr())
    )
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let epochs: usize = args.get(1).map_or(150, |a| a.parse().expect("EPOCHS"));
    let train: u64 = args.get(2).map_or(4, |a| a.parse().expect("TRAIN"));
    let test: u64 = args.get(3).map_or(6, |a| a.parse().expect("TEST"));
    let start_defaults = match args.get(4).map(String::as_str) {
        None | Some("random") => false,
        Some("defaults") => true,
        Some(x) => panic!("START must be random or defaults, not {x}"),
    };
    let seed: u64 = args.get(5).map_or(1, |a| a.parse().expect("SEED"));
    let threads: usize = args.get(6).map_or(0, |a| a.parse().expect("THREADS"));
    // η: the paper's 0.955 for 150 epochs; for a shorter run, the η that ends at the same
    // temperature (Υ_N = 0.955^150) unless given.
    let eta: f64 = match args.get(7).map(String::as_str) {
        None | Some("auto") => 0.955f64.powf(150.0 / epochs.max(1) as f64),
        Some(a) => a.parse().expect("ETA"),
    };
    let travel: f64 = args.get(8).map_or(0.0, |a| a.parse().expect("TRAVEL"));
    let cache = match args.get(9).map(String::as_str) {
        None | Some("on") => true,
        Some("off") => false,
        Some(x) => panic!("CACHE must be on or off, not {x}"),
    };
    let began = Instant::now();

    // Episodes: zone z uses seeds 10000·(z+1) + 1.. for training, + 5001.. for testing.
    let make = |z: usize, first: u64, n: u64| -> Vec<LabelledEpisode> {
        let seeds: Vec<u64> = (first..first + n).collect();
        par_map(threads, seeds.len(), |i| {
            episode(&ZONES[z], 10_000 * (z as u64 + 1) + seeds[i])
        })
    };
    let train_sets: Vec<Vec<LabelledEpisode>> =
        (0..ZONES.len()).map(|z| make(z, 1, train)).collect();
    let test_sets: Vec<Vec<LabelledEpisode>> =
        (0..ZONES.len()).map(|z| make(z, 5001, test)).collect();
    for (z, zone) in ZONES.iter().enumerate() {
        let ev = |s: &[LabelledEpisode]| s.iter().map(|e| e.events.len()).sum::<usize>();
        println!(
            "zone {} ({}): train {} episodes / {} events, test {} episodes / {} events",
            z + 1,
            zone.name,
            train_sets[z].len(),
            ev(&train_sets[z]),
            test_sets[z].len(),
            ev(&test_sets[z])
        );
    }
    println!(
        "episodes generated in {:.1} s\n",
        began.elapsed().as_secs_f64()
    );

    let space = table2_space();
    let mut base = IntrusionParams::default();
    base.centroid.track_travel = travel;
    let tunable = ImTunable { base };
    let defaults = ImTunable::vector(&base);
    let start = start_defaults.then_some(defaults.as_slice());
    let tune = |episodes: &[LabelledEpisode], seed: u64| {
        let settings = AnnealParams {
            epochs,
            seed,
            eta,
            ..AnnealParams::default()
        };
        let mut cost = if cache {
            ImCost::new(episodes, tunable, DISTANCE, threads)
        } else {
            ImCost::without_cache(episodes, tunable, DISTANCE, threads)
        };
        anneal_with(&space, &settings, start, &mut cost).expect("valid space")
    };

    let mut per_zone: Vec<Vec<f64>> = Vec::new();
    for (z, set) in train_sets.iter().enumerate() {
        let t = Instant::now();
        let cpu = common::thread_cpu_ns();
        let r = tune(set, seed + z as u64);
        println!(
            "zone {} tuned: J start {:.3} -> best {:.3} (training) in {:.1} s (this thread's CPU {:.1} s); J(v^) at epochs 1/20/50/100/last: {}",
            z + 1,
            r.start_cost,
            r.best_cost,
            t.elapsed().as_secs_f64(),
            (common::thread_cpu_ns() - cpu) * 1e-9,
            [0usize, 19, 49, 99, epochs.saturating_sub(1)]
                .iter()
                .filter_map(|&i| r.history.get(i).map(|e| format!("{:.3}", e.current)))
                .collect::<Vec<_>>()
                .join(" ")
        );
        println!("    {}", tunable.spec(&r.best));
        per_zone.push(r.best);
    }
    let all_train: Vec<LabelledEpisode> = train_sets.iter().flatten().cloned().collect();
    let t = Instant::now();
    let cpu = common::thread_cpu_ns();
    let all = tune(&all_train, seed + 100);
    println!(
        "all zones tuned: J start {:.3} -> best {:.3} (training) in {:.1} s (this thread's CPU {:.1} s)\n    {}",
        all.start_cost,
        all.best_cost,
        t.elapsed().as_secs_f64(),
        (common::thread_cpu_ns() - cpu) * 1e-9,
        tunable.spec(&all.best)
    );
    let averaged = average(&per_zone);
    println!("averaged set:\n    {}\n", tunable.spec(&averaged));

    println!("Held-out episodes (Accuracy Precision TPR FPR, %):");
    println!(
        "{:<22} {:^23} | {:^23} | {:^23} | {:^23}",
        "zone", "per-zone", "all-zones", "averaged", "defaults"
    );
    let mut sums = [0.0f64; 4];
    let mut totals = [Confusion::default(); 4];
    for (z, zone) in ZONES.iter().enumerate() {
        let sets = [&per_zone[z], &all.best, &averaged, &defaults];
        let cs: Vec<Confusion> = sets
            .iter()
            .map(|v| {
                confusion_over(&test_sets[z], tunable.params(v), DISTANCE)
                    .expect("valid parameters")
            })
            .collect();
        for k in 0..4 {
            sums[k] += cs[k].accuracy().unwrap_or(0.0);
            totals[k] += cs[k];
        }
        println!(
            "{:<22} {} | {} | {} | {}",
            format!("{} {}", z + 1, zone.name),
            row(&cs[0]),
            row(&cs[1]),
            row(&cs[2]),
            row(&cs[3])
        );
    }
    let n = ZONES.len() as f64;
    println!(
        "{:<22} {:5.1}                   | {:5.1}                   | {:5.1}                   | {:5.1}",
        "mean accuracy",
        100.0 * sums[0] / n,
        100.0 * sums[1] / n,
        100.0 * sums[2] / n,
        100.0 * sums[3] / n
    );
    println!(
        "{:<22} {} | {} | {} | {}",
        "pooled",
        row(&totals[0]),
        row(&totals[1]),
        row(&totals[2]),
        row(&totals[3])
    );
    println!(
        "\nepochs {epochs}, eta {eta:.4}, start {}, seed {seed}, track_travel {travel}, corner cache {}; total {:.1} s",
        if start_defaults { "defaults" } else { "random" },
        if cache { "on" } else { "off" },
        began.elapsed().as_secs_f64()
    );
}
