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
//! `CANDIDATES` is `AnnealParams::candidates` (candidates per epoch, default 1, the paper's),
//! `RESTART` `AnnealParams::restart` (return to the best set so far every `RESTART` epochs if
//! the walk drifted to a costlier one; default 0, never).
//!
//! `TEST_FIRST` is the first seed of the test episodes (default 5001, the held-out ones); a
//! value within the training seeds' range, e.g. `TRAIN=4 TEST=4 TEST_FIRST=5`, validates on
//! training episodes that the tuning did not use (for choosing settings without the held-out
//! ones). It must not overlap `1..=TRAIN`.
//!
//! `BASE` is an `intrusion(…)` spec of the fixed, untuned parameters of every set (as
//! `evstream tune --base`; default `intrusion`, the defaults), e.g. `intrusion(hold_us=300000)`
//! for the identity persistence of `features::centroid`; `TRAVEL` overrides its `track_travel`.
//!
//! ```sh
//! cargo run --release --example zone_tuning -- [EPOCHS=150] [TRAIN=4] [TEST=6] [START=random|defaults] [SEED=1] [THREADS=0] [ETA=auto] [TRAVEL=0] [CACHE=on|off] [CANDIDATES=1] [RESTART=0] [TEST_FIRST=5001] [BASE=intrusion]
//! ```

use std::time::Instant;

mod common;
mod zones;

use evstream::features::intrusion::IntrusionParams;
use evstream::metrics::detection::Confusion;
use evstream::tune::anneal::{AnnealParams, anneal_with};
use evstream::tune::episodes::ImCost;
use evstream::tune::im_params::{
    ImTunable, LabelledEpisode, average, confusion_over, table2_space,
};
use evstream::tune::parallel::par_map;
use zones::{DISTANCE, ZONES, episode};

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
    let candidates: usize = args.get(10).map_or(1, |a| a.parse().expect("CANDIDATES"));
    let restart: usize = args.get(11).map_or(0, |a| a.parse().expect("RESTART"));
    let test_first: u64 = args
        .get(12)
        .map_or(5001, |a| a.parse().expect("TEST_FIRST"));
    assert!(
        test_first > train,
        "TEST_FIRST must be above the training seeds 1..=TRAIN"
    );
    let began = Instant::now();

    // Episodes: zone z uses seeds 10000·(z+1) + 1.. for training, + 5001.. for testing.
    let make = |z: usize, first: u64, n: u64| -> Vec<LabelledEpisode> {
        let seeds: Vec<u64> = (first..first + n).collect();
        par_map(threads, seeds.len(), |i| {
            episode(&ZONES[z], zones::seed(z, seeds[i]))
        })
    };
    let train_sets: Vec<Vec<LabelledEpisode>> =
        (0..ZONES.len()).map(|z| make(z, 1, train)).collect();
    let test_sets: Vec<Vec<LabelledEpisode>> = (0..ZONES.len())
        .map(|z| make(z, test_first, test))
        .collect();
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
    let mut base = match args.get(13) {
        Some(text) => zones::intrusion_spec(text, "BASE"),
        None => IntrusionParams::default(),
    };
    base.centroid.track_travel = travel;
    let tunable = ImTunable { base };
    let defaults = ImTunable::vector(&base);
    let start = start_defaults.then_some(defaults.as_slice());
    let tune = |episodes: &[LabelledEpisode], seed: u64| {
        let settings = AnnealParams {
            epochs,
            seed,
            eta,
            candidates,
            restart,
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

    if test_first == 5001 {
        println!("Held-out episodes (Accuracy Precision TPR FPR, %):");
    } else {
        println!(
            "Validation episodes {test_first}..{} of the training range, not used by the tuning (Accuracy Precision TPR FPR, %):",
            test_first + test
        );
    }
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
        "\nepochs {epochs}, eta {eta:.4}, candidates {candidates}, restart {restart}, start {}, seed {seed}, track_travel {travel}, hold {} us, corner cache {}; total {:.1} s",
        if start_defaults { "defaults" } else { "random" },
        base.centroid.hold.as_micros(),
        if cache { "on" } else { "off" },
        began.elapsed().as_secs_f64()
    );
}
