//! The synthetic zones of the zone-tuning experiment (paper 002 §VI-A): shared by
//! `zone_tuning` and `im_errors`, so that the error analysis looks at exactly the episodes the
//! tuning uses.

#![allow(dead_code)]

use evstream::event::{SensorSize, TimeDelta};
use evstream::features::intrusion::IntrusionParams;
use evstream::sim::SceneParams;
use evstream::tune::im_params::LabelledEpisode;

/// A zone: a name and how its episodes differ from `SceneParams::new`.
pub struct Zone {
    /// Its name.
    pub name: &'static str,
    /// Camera vibration amplitude, pixels.
    pub vibration_px: f64,
    /// Camera vibration frequency, Hz.
    pub vibration_hz: f64,
    /// Contrast threshold.
    pub contrast: f64,
    /// Background-activity noise, events per second per pixel.
    pub noise_hz: f64,
    /// Intruder height, pixels.
    pub intruder_height: f64,
}

/// The five zones.
pub const ZONES: [Zone; 5] = [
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
/// Their sensor.
pub const SENSOR: SensorSize = match SensorSize::new(160, 120) {
    Some(s) => s,
    None => panic!(),
};
/// Centroid distance of a true positive: the CLI's 30 px on 346×260, scaled to this sensor.
pub const DISTANCE: f64 = 15.0;
/// Episode length (12 report windows of 100 ms).
pub const DURATION_MS: i64 = 1200;

/// Episode `seed` of `zone`.
pub fn episode(zone: &Zone, seed: u64) -> LabelledEpisode {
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

/// Seed of episode `k` of zone `z` (0-based): training episodes are `k = 1..=TRAIN`, held-out
/// ones `k = 5001..`.
pub fn seed(z: usize, k: u64) -> u64 {
    10_000 * (z as u64 + 1) + k
}

/// The parameters of an `intrusion(…)` spec given on the command line as `what` (as `evstream
/// tune` prints it); panics with a message naming `what` if it is not one valid such stage.
pub fn intrusion_spec(text: &str, what: &str) -> IntrusionParams {
    let parsed = evstream::spec::parse(text).unwrap_or_else(|e| panic!("{what}: {e}"));
    let [stage] = parsed.stages.as_slice() else {
        panic!("{what} is one intrusion(...) stage");
    };
    evstream::spec::Registry::standard()
        .read_params(stage, evstream::features::intrusion_params)
        .unwrap_or_else(|e| panic!("{what}: {e}"))
}
