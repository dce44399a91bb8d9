//! IM accuracy (paper 002 §V-B, Eqs. 2–6) on held-out synthetic episodes with the default
//! parameters: `sim::scene` episodes for seeds `FIRST..FIRST+N` (odd seeds have one intruder,
//! even seeds none — the `evstream sim scene` convention), the whole Algorithm 1 pipeline, and
//! the confusion counts against the episodes' ground truth, centroids matched within `DIST` px.
//!
//! ```sh
//! cargo run --release --example intrusion_accuracy -- [FIRST=1001] [N=20] [DIST=30]
//! ```
//!
//! The defaults were chosen on seeds 1–6; seeds from 1001 on were not looked at before.

use evstream::features::intrusion::{IntrusionMonitor, IntrusionParams};
use evstream::metrics::detection::{Confusion, evaluate};
use evstream::sim::SceneParams;
use evstream::stage::run_to_end;

fn pct(v: Option<f64>) -> String {
    v.map_or("n/a".into(), |v| format!("{:.1}%", 100.0 * v))
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let first: u64 = args.get(1).map_or(1001, |a| a.parse().expect("FIRST"));
    let n: u64 = args.get(2).map_or(20, |a| a.parse().expect("N"));
    let dist: f64 = args.get(3).map_or(30.0, |a| a.parse().expect("DIST"));
    let mut total = Confusion::default();
    let mut events = 0usize;
    for seed in first..first + n {
        let episode = SceneParams::episode(seed).generate();
        let mut im = IntrusionMonitor::new(episode.sensor, IntrusionParams::default()).unwrap();
        let reports = run_to_end(&mut im, &episode.events);
        let c = evaluate(&episode.labels, &reports, dist);
        events += episode.events.len();
        println!(
            "seed {seed}: {} events, intruders {}: tp {} fp {} tn {} fn {}",
            episode.events.len(),
            SceneParams::episode(seed).intruders,
            c.tp,
            c.fp,
            c.tn,
            c.fn_
        );
        total += c;
    }
    println!(
        "\n{n} episodes ({events} events), centroid distance < {dist} px: TP {} FP {} TN {} FN {}",
        total.tp, total.fp, total.tn, total.fn_
    );
    println!(
        "Accuracy {}  Precision {}  TPR {}  FPR {}",
        pct(total.accuracy()),
        pct(total.precision()),
        pct(total.tpr()),
        pct(total.fpr())
    );
}
