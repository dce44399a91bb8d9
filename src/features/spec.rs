//! The features' entries in the spec [`Registry`]: every stage with all its parameters.

use alloc::boxed::Box;
use alloc::string::{String, ToString};

use alloc::vec::Vec;

use super::arc_star::{ArcStar, ArcStarParams};
use super::centroid::CentroidParams;
use super::cluster::{ClusterFilter, ClusterParams};
use super::fa_harris::{FaHarris, FaHarrisParams};
use super::intrusion::{IntrusionFilter, IntrusionParams};
use super::tracker::{TrackerFilter, TrackerParams};
use crate::filter::apm::ApmParams;
use crate::params::ParamError;
use crate::spec::{ParamDoc, ParamReader, Registry, SpecError, StageInfo};

/// The APM parameters of the `intrusion` preset (`apm_l`, `apm_n`, `apm_omega`), with the IM
/// pipeline's defaults ([`IntrusionParams::default`]); the stand-alone `apm` stage is
/// `filter::apm`'s own registry entry.
fn apm_docs() -> Vec<ParamDoc> {
    let d = IntrusionParams::default().apm;
    alloc::vec![
        ParamDoc::new("l", d.l, "APM window size l, pixels (5..=40)"),
        ParamDoc::new("n", d.n_a, "APM buffer n^A, events (50..=500)"),
        ParamDoc::new(
            "omega",
            d.omega,
            "APM attention threshold ω on the normalised map, [0, 1]"
        ),
    ]
}

fn apm_params(p: &mut ParamReader<'_>, pre: &str) -> Result<ApmParams, SpecError> {
    let d = IntrusionParams::default().apm;
    Ok(ApmParams {
        l: p.get(&alloc::format!("{pre}l"), d.l)?,
        n_a: p.get(&alloc::format!("{pre}n"), d.n_a)?,
        omega: p.get(&alloc::format!("{pre}omega"), d.omega)?,
    })
}

fn tracker_docs() -> Vec<ParamDoc> {
    let d = TrackerParams::default();
    alloc::vec![
        ParamDoc::new("n", d.buffer, "SAeF buffer n^T, features (>= 1)"),
        ParamDoc::new(
            "nu",
            d.nu,
            "candidate if more than nu neighbouring features"
        ),
        ParamDoc::new(
            "radius",
            d.radius,
            "half-size of the neighbourhood counted for nu, pixels"
        ),
        ParamDoc::new(
            "d",
            d.max_distance,
            "feature-track association distance, pixels (> 0)"
        ),
    ]
}

fn tracker_params(p: &mut ParamReader<'_>, pre: &str) -> Result<TrackerParams, SpecError> {
    let d = TrackerParams::default();
    Ok(TrackerParams {
        buffer: p.get(&alloc::format!("{pre}n"), d.buffer)?,
        nu: p.get(&alloc::format!("{pre}nu"), d.nu)?,
        radius: p.get(&alloc::format!("{pre}radius"), d.radius)?,
        max_distance: p.get(&alloc::format!("{pre}d"), d.max_distance)?,
    })
}

fn cluster_docs() -> Vec<ParamDoc> {
    let d = ClusterParams::default();
    alloc::vec![
        ParamDoc::new("n", d.buffer, "clustering buffer n^C, events (>= 1)"),
        ParamDoc::new("r", d.radius, "Manhattan proximity radius r, pixels (>= 1)"),
        ParamDoc::new("kappa", d.samples, "members sampled per cluster κ"),
        ParamDoc::new(
            "alpha",
            d.alpha,
            "moving-average weight α of the new event, [0, 1]"
        ),
        ParamDoc::new("seed", d.seed, "seed of the member sampling"),
    ]
}

fn cluster_params(p: &mut ParamReader<'_>, pre: &str) -> Result<ClusterParams, SpecError> {
    let d = ClusterParams::default();
    Ok(ClusterParams {
        buffer: p.get(&alloc::format!("{pre}n"), d.buffer)?,
        radius: p.get(&alloc::format!("{pre}r"), d.radius)?,
        samples: p.get(&alloc::format!("{pre}kappa"), d.samples)?,
        alpha: p.get(&alloc::format!("{pre}alpha"), d.alpha)?,
        seed: p.get(&alloc::format!("{pre}seed"), d.seed)?,
    })
}

/// Every parameter of the `intrusion` preset, prefixed by module (`apm_l`, `cluster_r`, …).
pub fn intrusion_docs() -> Vec<ParamDoc> {
    let c = CentroidParams::default();
    let f = FaHarrisParams::default();
    let mut v = alloc::vec![
        ParamDoc::new(
            "filter_us",
            f.filter.as_micros(),
            "FA-Harris filter window, microseconds"
        ),
        ParamDoc::new("threshold", f.threshold, "FA-Harris score threshold"),
    ];
    // The module parameters under their prefixed names (names are `&'static str`).
    let names: [(&str, &[&'static str]); 3] = [
        (
            "tracker",
            &["tracker_n", "tracker_nu", "tracker_radius", "tracker_d"],
        ),
        ("apm", &["apm_l", "apm_n", "apm_omega"]),
        (
            "cluster",
            &[
                "cluster_n",
                "cluster_r",
                "cluster_kappa",
                "cluster_alpha",
                "cluster_seed",
            ],
        ),
    ];
    for (module, prefixed) in names {
        let docs = match module {
            "tracker" => tracker_docs(),
            "apm" => apm_docs(),
            _ => cluster_docs(),
        };
        for (mut d, name) in docs.into_iter().zip(prefixed.iter()) {
            d.name = name;
            v.push(d);
        }
    }
    v.extend([
        ParamDoc::new(
            "lambda",
            c.min_events,
            "λ: events a cluster needs to be an intruder",
        ),
        ParamDoc::new(
            "min_tracks",
            c.min_tracks,
            "feature tracks an intruder's box must hold",
        ),
        ParamDoc::new(
            "margin",
            c.margin,
            "pixels around the box when counting tracks",
        ),
        ParamDoc::new("gate", c.gate, "centroid-track gate, pixels"),
        ParamDoc::new(
            "max_age_us",
            c.max_age.as_micros(),
            "unseen centroid tracks kept, µs",
        ),
        ParamDoc::new(
            "track_travel",
            c.track_travel,
            "pixels a feature track must have moved from its start to count (0: any)",
        ),
        ParamDoc::new(
            "hold_us",
            c.hold.as_micros(),
            "a confirmed intruder's track stays one without corners this long, µs (0: off)",
        ),
        ParamDoc::new("period_us", 100_000, "report period, microseconds"),
    ]);
    v
}

/// Reads the `intrusion` preset's parameters (see [`intrusion_docs`]).
pub fn intrusion_params(p: &mut ParamReader<'_>) -> Result<IntrusionParams, SpecError> {
    let f = FaHarrisParams::default();
    let c = CentroidParams::default();
    Ok(IntrusionParams {
        corners: FaHarrisParams {
            filter: p.micros("filter_us", f.filter)?,
            threshold: p.get("threshold", f.threshold)?,
        },
        tracker: tracker_params(p, "tracker_")?,
        apm: apm_params(p, "apm_")?,
        cluster: cluster_params(p, "cluster_")?,
        centroid: CentroidParams {
            min_events: p.get("lambda", c.min_events)?,
            min_tracks: p.get("min_tracks", c.min_tracks)?,
            margin: p.get("margin", c.margin)?,
            gate: p.get("gate", c.gate)?,
            max_age: p.micros("max_age_us", c.max_age)?,
            track_travel: p.get("track_travel", c.track_travel)?,
            hold: p.micros("hold_us", c.hold)?,
        },
        period: p.micros("period_us", crate::event::TimeDelta::from_millis(100))?,
    })
}

/// Every parameter of the `intrusion` preset with its value in `p`, formatted so that
/// [`intrusion_params`] reads it back exactly (integers as integers, `f64` in Rust's shortest
/// round-trip form, times in microseconds), in [`intrusion_docs`] order. `period_us` is the
/// period in effect (a zero period stands for the default 100 ms).
pub fn intrusion_values(p: &IntrusionParams) -> Vec<(&'static str, String)> {
    let period = if p.period.as_micros() == 0 {
        100_000
    } else {
        p.period.as_micros()
    };
    alloc::vec![
        ("filter_us", p.corners.filter.as_micros().to_string()),
        ("threshold", p.corners.threshold.to_string()),
        ("tracker_n", p.tracker.buffer.to_string()),
        ("tracker_nu", p.tracker.nu.to_string()),
        ("tracker_radius", p.tracker.radius.to_string()),
        ("tracker_d", p.tracker.max_distance.to_string()),
        ("apm_l", p.apm.l.to_string()),
        ("apm_n", p.apm.n_a.to_string()),
        ("apm_omega", p.apm.omega.to_string()),
        ("cluster_n", p.cluster.buffer.to_string()),
        ("cluster_r", p.cluster.radius.to_string()),
        ("cluster_kappa", p.cluster.samples.to_string()),
        ("cluster_alpha", p.cluster.alpha.to_string()),
        ("cluster_seed", p.cluster.seed.to_string()),
        ("lambda", p.centroid.min_events.to_string()),
        ("min_tracks", p.centroid.min_tracks.to_string()),
        ("margin", p.centroid.margin.to_string()),
        ("gate", p.centroid.gate.to_string()),
        ("max_age_us", p.centroid.max_age.as_micros().to_string()),
        ("track_travel", p.centroid.track_travel.to_string()),
        ("hold_us", p.centroid.hold.as_micros().to_string()),
        ("period_us", period.to_string()),
    ]
}

fn spec_err(p: &crate::spec::ParamReader<'_>, e: ParamError) -> SpecError {
    SpecError::new(p.spec().position, e.to_string())
}

/// Registers `fa_harris`, `arc_star`, `tracker`, `apm`, `cluster` and `intrusion` in `r`.
pub fn register_stages(r: &mut Registry) {
    r.register(StageInfo {
        name: "fa_harris",
        summary: "FA-Harris corners (Li et al. 2019), exactly as the reference code: keeps the \
                  events it flags as corners",
        params: || {
            let d = FaHarrisParams::default();
            alloc::vec![
                ParamDoc::new(
                    "filter_us",
                    d.filter.as_micros(),
                    "same-polarity filter window, microseconds (>= 0)"
                ),
                ParamDoc::new(
                    "threshold",
                    d.threshold,
                    "Harris score threshold (R > threshold)"
                ),
            ]
        },
        build: |p, ctx| {
            let d = FaHarrisParams::default();
            let params = FaHarrisParams {
                filter: p.micros("filter_us", d.filter)?,
                threshold: p.get("threshold", d.threshold)?,
            };
            let stage = FaHarris::new(ctx.sensor, params).map_err(|e| spec_err(p, e))?;
            Ok(Box::new(stage))
        },
    });
    r.register(StageInfo {
        name: "arc_star",
        summary: "Arc* corners (Alzugaray & Chli 2018), exactly as the reference code: keeps \
                  the events it flags as corners",
        params: || {
            let d = ArcStarParams::default();
            alloc::vec![ParamDoc::new(
                "filter_us",
                d.filter.as_micros(),
                "same-polarity filter window, microseconds (>= 0)"
            )]
        },
        build: |p, ctx| {
            let d = ArcStarParams::default();
            let params = ArcStarParams {
                filter: p.micros("filter_us", d.filter)?,
            };
            let stage = ArcStar::new(ctx.sensor, params).map_err(|e| spec_err(p, e))?;
            Ok(Box::new(stage))
        },
    });
    r.register(StageInfo {
        name: "tracker",
        summary: "feature tracking (paper 002 Algorithm 2) after a corner detector: keeps the \
                  features that created or updated a track",
        params: tracker_docs,
        build: |p, ctx| {
            let params = tracker_params(p, "")?;
            let stage = TrackerFilter::new(ctx.sensor, params).map_err(|e| spec_err(p, e))?;
            Ok(Box::new(stage))
        },
    });
    r.register(StageInfo {
        name: "cluster",
        summary: "asynchronous clustering (paper 002 Algorithm 3): keeps events whose cluster \
                  holds at least min_events events",
        params: || {
            let mut v = cluster_docs();
            v.push(ParamDoc::new(
                "min_events",
                30,
                "events a cluster needs for its events to pass",
            ));
            v
        },
        build: |p, _ctx| {
            let params = cluster_params(p, "")?;
            let min_events = p.get("min_events", 30usize)?;
            let stage = ClusterFilter::new(params, min_events).map_err(|e| spec_err(p, e))?;
            Ok(Box::new(stage))
        },
    });
    r.register(StageInfo {
        name: "intrusion",
        summary: "the whole intrusion-monitoring pipeline of paper 002 (Algorithm 1: FA-Harris \
                  -> tracking, APM -> clustering -> centroid tracking): keeps the events of \
                  reported intruders; reports every period_us (`run --detections`)",
        params: intrusion_docs,
        build: |p, ctx| {
            let params = intrusion_params(p)?;
            let stage = IntrusionFilter::new(ctx.sensor, params).map_err(|e| spec_err(p, e))?;
            Ok(Box::new(stage))
        },
    });
}
