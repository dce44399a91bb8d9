//! Error analysis of the IM decision (paper 002 §IV, Algorithm 1) on the zone experiment's
//! **training** episodes (`zone_tuning`'s seeds 1..=TRAIN of every zone; the held-out seeds
//! 5001.. are never read here): for every missed window (FN) and every false alarm (FP) of one
//! parameter set, why.
//!
//! The monitor is run event by event; just before the first event of a new window, the state a
//! report at the window's end reads (clusters, feature tracks, intruders) is kept, together with
//! what the window's events did inside the labelled box (events, corners, events that passed the
//! APM). Each error falls into the first category that fits, in this order:
//!
//! FN (a labelled intruder, no report within `DISTANCE` of its centroid):
//! - `edge`: the labelled box touches the sensor's left or right border (entering or leaving;
//!   the label counts it from a fifth of its width on the sensor), with `<1/2 visible` when less
//!   than half its width is, and `< lambda events in box` when the window's events in the box
//!   could not make a cluster of `λ` at all (a label the events do not support);
//! - `far report`: a report exists but its centroid is ≥ `DISTANCE` from the label's (with
//!   `merged` when the reported box is more than twice the label's area: merged with
//!   background);
//! - `few events`: fewer than `λ` events of the window's attended events fell in the box;
//! - `small cluster`: no live cluster with ≥ `λ` events has its centroid in the box grown by
//!   `DISTANCE` (the events are there but split over clusters or already forgotten: `n^C`);
//! - `no corner`: such a cluster exists, no corner fired in the box in the window;
//! - `no track`: corners fired but no feature track (with `track_travel`) is in the cluster's
//!   grown box (not confirmed by Algorithm 2, or too little travel);
//! - `other`.
//!
//! FP (a report nobody is at):
//! - `extra`: the window is labelled (a second report next to a matched or missed intruder: a
//!   split cluster);
//! - `edge`: no label now but the episode labels an intruder in the previous or next window
//!   (leaving or entering; its events are still clustered, or it is under the fifth-of-width
//!   rule);
//! - `static`: an episode without intruder, or far from its windows, and no live feature track
//!   in the reported box moved ≥ 3 px (vibrating texture);
//! - `moving`: the same, with a track that moved.
//!
//! ```sh
//! cargo run --release --example im_errors -- [TRAIN=8] [TRAVEL=3] [SPEC]
//! ```
//! `SPEC` is an `intrusion(…)` spec (default: the defaults with `TRAVEL`), as `evstream tune`
//! prints it. One line per error with `-v` as the last argument.

mod zones;

use std::collections::BTreeMap;

use evstream::event::Event;
use evstream::features::intrusion::{IntrusionMonitor, IntrusionParams};
use evstream::features::tracker::Track;
use evstream::metrics::detection::{Detection, Intruder, compare_window};
use evstream::stage::Stage;
use evstream::tune::im_params::LabelledEpisode;
use zones::{DISTANCE, SENSOR, ZONES, episode};

/// A live cluster: centroid, events, bounding box `(x0, y0, x1, y1)`.
type ClusterView = ((f64, f64), usize, (u16, u16, u16, u16));

/// What a report at a window's end reads, and what the window did in the labelled box.
#[derive(Default)]
struct Window {
    t: i64,
    truth: Vec<Intruder>,
    reported: Vec<Intruder>,
    /// (centroid, events, bbox) of the live clusters.
    clusters: Vec<ClusterView>,
    tracks: Vec<Track>,
    /// Centroids of clusters with ≥ λ events bound to a centroid track already reported as an
    /// intruder in an earlier window of the episode.
    held: Vec<(f64, f64)>,
    events_in: usize,
    attended_in: usize,
    corners_in: usize,
}

fn inside(i: &Intruder, x: f64, y: f64, grow: f64) -> bool {
    (x - i.cx).abs() <= i.w / 2.0 + grow && (y - i.cy).abs() <= i.h / 2.0 + grow
}

fn windows(ep: &LabelledEpisode, params: IntrusionParams) -> Vec<Window> {
    let period = 100_000i64;
    let mut labels: BTreeMap<i64, Vec<Intruder>> = BTreeMap::new();
    for d in &ep.labels {
        let v = labels.entry(d.t.0).or_default();
        if let Some(i) = d.intruder {
            v.push(i);
        }
    }
    let mut im = IntrusionMonitor::new(ep.sensor, params).expect("valid parameters");
    let mut out: Vec<Window> = Vec::new();
    let mut reports: Vec<Detection> = Vec::new();
    let mut cur = Window::default();
    let mut end: Option<i64> = None;
    let mut seen: std::collections::BTreeSet<u32> = std::collections::BTreeSet::new();
    let mut snapshot = |im: &IntrusionMonitor, cur: &mut Window| {
        im.intruders_now(&mut cur.reported);
        cur.clusters = im
            .clusters()
            .clusters()
            .map(|(_, c)| (c.centroid(), c.len(), c.bbox()))
            .collect();
        cur.tracks = im.tracker().tracks().to_vec();
        let lambda = im.params().centroid.min_events;
        cur.held = im
            .centroids()
            .tracks()
            .iter()
            .filter(|tr| seen.contains(&tr.id))
            .filter_map(|tr| tr.cluster)
            .filter_map(|(slot, id)| im.clusters().get(slot).filter(|c| c.id() == id))
            .filter(|c| c.len() >= lambda)
            .map(|c| c.centroid())
            .collect();
        for i in &cur.reported {
            seen.insert(i.track_id);
        }
    };
    let fresh = |t: i64, labels: &BTreeMap<i64, Vec<Intruder>>| Window {
        t,
        truth: labels.get(&t).cloned().unwrap_or_default(),
        ..Window::default()
    };
    for e in &ep.events {
        let e: &Event = e;
        let mut w_end = *end.get_or_insert_with(|| (e.t.0.div_euclid(period) + 1) * period);
        if cur.t == 0 {
            cur = fresh(w_end, &labels);
        }
        while e.t.0 >= w_end {
            snapshot(&im, &mut cur);
            out.push(std::mem::take(&mut cur));
            w_end += period;
            cur = fresh(w_end, &labels);
        }
        end = Some(w_end);
        let step = im.step(e, &mut reports);
        let (x, y) = (f64::from(e.x), f64::from(e.y));
        if cur.truth.iter().any(|i| inside(i, x, y, 0.0)) {
            cur.events_in += 1;
            cur.corners_in += usize::from(step.corner);
            cur.attended_in += usize::from(step.cluster.is_some());
        }
    }
    snapshot(&im, &mut cur);
    out.push(cur);
    // The snapshots are what the monitor reported (checked, so the analysis is of the real
    // reports).
    im.flush(&mut reports);
    for w in &out {
        let r: Vec<Intruder> = reports
            .iter()
            .filter(|d| d.t.0 == w.t)
            .filter_map(|d| d.intruder)
            .collect();
        assert_eq!(r, w.reported, "snapshot differs from the report at {}", w.t);
    }
    out
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let verbose = args.last().is_some_and(|a| a == "-v");
    let args: Vec<&String> = args.iter().filter(|a| *a != "-v").collect();
    let train: u64 = args.get(1).map_or(8, |a| a.parse().expect("TRAIN"));
    let travel: f64 = args.get(2).map_or(3.0, |a| a.parse().expect("TRAVEL"));
    let params = match args.get(3) {
        Some(text) => zones::intrusion_spec(text, "SPEC"),
        None => {
            let mut p = IntrusionParams::default();
            p.centroid.track_travel = travel;
            p
        }
    };
    let lambda = params.centroid.min_events;
    let tt = params.centroid.track_travel;
    let (sw, _) = (f64::from(SENSOR.width()), f64::from(SENSOR.height()));
    println!(
        "training episodes 1..={train} of each zone; lambda {lambda}, track_travel {tt}, distance {DISTANCE}"
    );
    let mut grand: BTreeMap<String, usize> = BTreeMap::new();
    for (z, zone) in ZONES.iter().enumerate() {
        let mut cats: BTreeMap<String, usize> = BTreeMap::new();
        let (mut tp, mut tn, mut fp, mut fn_) = (0, 0, 0, 0);
        for k in 1..=train {
            let seed = zones::seed(z, k);
            let ep = episode(zone, seed);
            let ws = windows(&ep, params);
            let labelled: Vec<bool> = ws.iter().map(|w| !w.truth.is_empty()).collect();
            for (n, w) in ws.iter().enumerate() {
                let c = compare_window(&w.truth, &w.reported, DISTANCE);
                tp += c.tp;
                tn += c.tn;
                fp += c.fp;
                fn_ += c.fn_;
                let mut why: Vec<String> = Vec::new();
                if c.fn_ > 0 {
                    // The missed truths: those with no report within DISTANCE (one intruder per
                    // episode, so that is every truth when fn_ > 0).
                    for g in &w.truth {
                        let near = w
                            .reported
                            .iter()
                            .map(|d| libm::hypot(d.cx - g.cx, d.cy - g.cy))
                            .fold(f64::INFINITY, f64::min);
                        if near < DISTANCE {
                            continue;
                        }
                        let full_w = 0.64 * (g.h - 1.0);
                        let at_edge = g.cx - g.w / 2.0 <= 0.5 || g.cx + g.w / 2.0 >= sw - 0.5;
                        let cluster = w
                            .clusters
                            .iter()
                            .filter(|(c, n, _)| *n >= lambda && inside(g, c.0, c.1, DISTANCE))
                            .max_by_key(|(_, n, _)| *n);
                        let tracked = cluster.is_some_and(|(_, _, b)| {
                            let m = params.centroid.margin;
                            w.tracks.iter().any(|f| {
                                f.x >= f64::from(b.0) - m
                                    && f.x <= f64::from(b.2) + m
                                    && f.y >= f64::from(b.1) - m
                                    && f.y <= f64::from(b.3) + m
                                    && f.travel() >= tt
                            })
                        });
                        let cat = if at_edge {
                            if w.events_in < lambda {
                                "FN edge, < lambda events in box".to_string()
                            } else if g.w < 0.5 * full_w {
                                "FN edge <1/2 visible".to_string()
                            } else {
                                "FN edge >=1/2 visible".to_string()
                            }
                        } else if near.is_finite() {
                            let merged = w.reported.iter().any(|d| d.w * d.h > 2.0 * g.w * g.h);
                            format!("FN far report{}", if merged { " merged" } else { "" })
                        } else if w.attended_in < lambda {
                            "FN few events".to_string()
                        } else if cluster.is_none() {
                            "FN small cluster".to_string()
                        } else if w.corners_in == 0 {
                            "FN no corner".to_string()
                        } else if !tracked {
                            "FN no track".to_string()
                        } else {
                            "FN other".to_string()
                        };
                        if verbose {
                            println!(
                                "  zone {} seed {seed} t {:.1}: {cat}; label ({:.0},{:.0}) {:.0}x{:.0} of {:.0} wide, window: {} events / {} attended / {} corners in box; nearest report {near:.1} px; biggest near cluster {:?}",
                                z + 1,
                                w.t as f64 * 1e-6,
                                g.cx,
                                g.cy,
                                g.w,
                                g.h,
                                full_w,
                                w.events_in,
                                w.attended_in,
                                w.corners_in,
                                cluster.map(|c| c.1)
                            );
                            let near: Vec<String> = w
                                .clusters
                                .iter()
                                .filter(|(c, _, _)| inside(g, c.0, c.1, DISTANCE))
                                .map(|(c, n, b)| format!("{n}@({:.0},{:.0}) {:?}", c.0, c.1, b))
                                .collect();
                            let tr: Vec<String> = w
                                .tracks
                                .iter()
                                .filter(|f| inside(g, f.x, f.y, 3.0))
                                .map(|f| {
                                    format!(
                                        "({:.0},{:.0}) travel {:.1} age {:.0} ms",
                                        f.x,
                                        f.y,
                                        f.travel(),
                                        (w.t - f.born.0) as f64 * 1e-3
                                    )
                                })
                                .collect();
                            println!(
                                "      clusters near: {}; {} live clusters in all; tracks in box: {}",
                                near.join(", "),
                                w.clusters.len(),
                                tr.join(", ")
                            );
                        }
                        let held = w
                            .held
                            .iter()
                            .any(|c| libm::hypot(c.0 - g.cx, c.1 - g.cy) < DISTANCE);
                        why.push(if held { format!("{cat} (held)") } else { cat });
                    }
                }
                if c.fp > 0 {
                    let near_label =
                        (n > 0 && labelled[n - 1]) || labelled.get(n + 1) == Some(&true);
                    // The unmatched reports: farthest from any truth first.
                    let mut rs: Vec<(f64, &Intruder)> = w
                        .reported
                        .iter()
                        .map(|d| {
                            let dist = w
                                .truth
                                .iter()
                                .map(|g| libm::hypot(d.cx - g.cx, d.cy - g.cy))
                                .fold(f64::INFINITY, f64::min);
                            (dist, d)
                        })
                        .collect();
                    rs.sort_by(|a, b| b.0.total_cmp(&a.0));
                    for (_, d) in rs.iter().take(c.fp as usize) {
                        let moved = w
                            .tracks
                            .iter()
                            .any(|f| inside(d, f.x, f.y, 3.0) && f.travel() >= 3.0);
                        let cat = if !w.truth.is_empty() {
                            "FP extra"
                        } else if near_label {
                            "FP edge"
                        } else if moved {
                            "FP moving"
                        } else {
                            "FP static"
                        };
                        if verbose {
                            println!(
                                "  zone {} seed {seed} t {:.1}: {cat}; report ({:.0},{:.0}) {:.0}x{:.0}",
                                z + 1,
                                w.t as f64 * 1e-6,
                                d.cx,
                                d.cy,
                                d.w,
                                d.h
                            );
                        }
                        why.push(cat.to_string());
                    }
                }
                for c in why {
                    *cats.entry(c.clone()).or_default() += 1;
                    *grand.entry(c).or_default() += 1;
                }
            }
        }
        let total = tp + tn + fp + fn_;
        println!(
            "zone {} ({}): {} outcomes, TP {tp} TN {tn} FP {fp} FN {fn_}, accuracy {:.1} %",
            z + 1,
            zone.name,
            total,
            100.0 * (tp + tn) as f64 / total.max(1) as f64
        );
        print_counts(&cats);
    }
    println!("all zones:");
    print_counts(&grand);
}

/// One line per error category: name and count.
fn print_counts(counts: &BTreeMap<String, usize>) {
    for (c, n) in counts {
        println!("    {c:<24} {n}");
    }
}
