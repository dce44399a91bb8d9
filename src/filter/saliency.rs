//! Saliency temporal sampling: drop the events that follow their predecessor too closely in time
//! and space (paper 000, §3.5).
//!
//! The paper scores every event with
//!
//! ```text
//! S(e) = (Δt_e / σ_t) · (|Δx_e| + |Δy_e|) / σ_xy
//! ```
//!
//! and keeps it iff `S(e) > τ`, "Δt_e the inter-event time, Δx_e, Δy_e the spatial
//! displacements" — "if the event is too close in time and space to its predecessor, it is
//! discarded". It does not say which event is the predecessor.
//!
//! # The predecessor, on a real sensor
//!
//! The literal reading — the previous event of the whole stream — measures nothing on a real
//! sensor: at a million events per second the previous event is usually on another edge, far
//! away, one microsecond earlier, so `S` would be the sensor's event rate times a random
//! distance. Saliency is local. Here the predecessor of `e` is **the most recent earlier event
//! in the `(2ρ + 1) × (2ρ + 1)` neighbourhood of `e`'s pixel, `e`'s own pixel included**
//! (`ρ` = [`SaliencyParams::radius`], default 1: the 3 × 3 neighbourhood), read from a surface of
//! active events (the last timestamp per pixel, of every event, kept or not):
//!
//! - `Δt_e = t_e − t_pred`, and `(Δx_e, Δy_e)` = the pixel offset from the predecessor to `e`.
//!   Among equally recent neighbours the nearest (smallest `|Δx| + |Δy|`) is the predecessor.
//! - A pixel that fires again before anything else nearby did has distance 0 to its
//!   predecessor, so `S = 0` and it is dropped at any `τ ≥ 0`: the repeats of a burst and hot
//!   pixels are the redundant events. An event that follows a neighbour within microseconds (the
//!   same edge arriving) scores low; an event in a neighbourhood that was quiet for long scores
//!   high.
//! - With no predecessor at all (nothing ever fired in the neighbourhood) `S = +∞`: the first
//!   event of a region is kept.
//! - Polarity is ignored (the formula has none). An event older than its predecessor (input out
//!   of time order) has `Δt < 0`, so `S ≤ 0`: dropped. The surface is written after the score,
//!   whether the event is kept or not, so `S` is a function of the input alone and raising `τ`
//!   keeps a subset.
//!
//! `S` is computed as `Δt · (|Δx| + |Δy|) · (1 / (σ_t · σ_xy))` in `f64`. `σ_t` and `σ_xy` only
//! give `τ` a unit-free meaning (the decision depends on `τ · σ_t · σ_xy` alone).
//!
//! # Threshold: fixed, or adaptive to a keep fraction
//!
//! The paper reports a τ "that discards ≈ 70 % of events", found by hand. With
//! [`SaliencyParams::keep`] = `Some(q)` the threshold follows the stream so that a fraction `q`
//! of the events is kept: after each event, `τ ← τ · e^{η(1 − q)}` if it was kept and
//! `τ ← τ · e^{−η q}` if not (a Robbins–Monro quantile tracker in `ln τ`, `η` =
//! [`SaliencyParams::rate`]). Over any `N` events with `K` kept,
//! `ln(τ_end / τ_start) = η (K − q N)`, so `|K/N − q| = |ln(τ_end / τ_start)| / (η N)`: the
//! kept fraction converges to `q` whenever `τ` stays bounded (it does unless more than `1 − q`
//! of the events score 0, or more than `q` score `+∞`). `τ` is clamped to
//! `[`[`TAU_MIN`]`, `[`TAU_MAX`]`]`. The update depends only on the event sequence, so it is
//! deterministic and packetisation invariant; it costs one multiplication per event.
//!
//! One event costs `(2ρ + 1)²` loads and compares, one store and a few float operations;
//! nothing is allocated per event. Events outside the sensor touch no state and are filtered;
//! [`Saliency::outside_sensor`] counts them.

use alloc::vec;
use alloc::vec::Vec;

use crate::event::{Event, SensorSize, TimeDelta};
use crate::params::ParamError;
use crate::stage::{Stage, StageStats};

/// Smallest threshold the adaptive mode goes down to.
pub const TAU_MIN: f64 = 1e-12;
/// Largest threshold the adaptive mode goes up to.
pub const TAU_MAX: f64 = 1e12;
/// Largest neighbourhood radius `ρ`.
pub const RADIUS_MAX: u16 = 7;

/// "Never fired": the surface's initial value and border.
const NEVER: i64 = i64::MIN;

/// Parameters of [`Saliency`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SaliencyParams {
    /// Time scale `σ_t` (spec name `sigma_t_us`), positive. Default 1000 µs.
    pub sigma_t: TimeDelta,
    /// Spatial scale `σ_xy` in pixels (spec name `sigma_xy`), finite and positive. Default 1.
    pub sigma_xy: f64,
    /// Neighbourhood radius `ρ` in which the predecessor is sought (spec name `radius`),
    /// `1 ..= 7`. Default 1 (3 × 3).
    pub radius: u16,
    /// Threshold `τ`: an event is kept iff `S > τ` (spec name `tau`). With `keep` set, the
    /// initial value of the adaptive threshold, in `[TAU_MIN, TAU_MAX]`; otherwise fixed,
    /// finite and `≥ 0`. Default 1.
    pub tau: f64,
    /// Target fraction of events to keep (spec name `keep`), `0 < q ≤ 1`; `None` for a fixed
    /// `τ`. Default `Some(0.3)`: paper 000's operating point, ≈ 70 % discarded.
    pub keep: Option<f64>,
    /// Adaptation rate `η` of the threshold (spec name `rate`), `0 < η ≤ 1`: the relative step
    /// of `τ` per event is at most `η`. Default 0.01.
    pub rate: f64,
}

impl Default for SaliencyParams {
    fn default() -> Self {
        SaliencyParams {
            sigma_t: TimeDelta::from_micros(1_000),
            sigma_xy: 1.0,
            radius: 1,
            tau: 1.0,
            keep: Some(0.3),
            rate: 0.01,
        }
    }
}

impl SaliencyParams {
    /// Parameters for a fixed threshold `tau` (other fields default).
    pub fn fixed(tau: f64) -> Self {
        SaliencyParams {
            tau,
            keep: None,
            ..SaliencyParams::default()
        }
    }

    /// Parameters adapting the threshold to keep the fraction `keep` (other fields default).
    pub fn adaptive(keep: f64) -> Self {
        SaliencyParams {
            keep: Some(keep),
            ..SaliencyParams::default()
        }
    }

    /// Checks the ranges documented on each field.
    pub fn validate(&self) -> Result<(), ParamError> {
        let err =
            |param, value: f64, expected| Err(ParamError::new("saliency", param, value, expected));
        if !self.sigma_t.is_positive() {
            return Err(ParamError::new(
                "saliency",
                "sigma_t_us",
                self.sigma_t.as_micros(),
                "> 0",
            ));
        }
        if !(self.sigma_xy.is_finite() && self.sigma_xy > 0.0) {
            return err("sigma_xy", self.sigma_xy, "finite and > 0");
        }
        if !(1..=RADIUS_MAX).contains(&self.radius) {
            return Err(ParamError::new(
                "saliency",
                "radius",
                self.radius,
                "1 ..= 7",
            ));
        }
        match self.keep {
            None => {
                if !(self.tau.is_finite() && self.tau >= 0.0) {
                    return err("tau", self.tau, "finite and >= 0");
                }
            }
            Some(q) => {
                if !(q > 0.0 && q <= 1.0) {
                    return err("keep", q, "0 < keep <= 1");
                }
                if !(TAU_MIN..=TAU_MAX).contains(&self.tau) {
                    return err("tau", self.tau, "1e-12 ..= 1e12 when adaptive");
                }
                if !(self.rate > 0.0 && self.rate <= 1.0) {
                    return err("rate", self.rate, "0 < rate <= 1");
                }
            }
        }
        Ok(())
    }
}

/// The saliency sampling stage (spec name `saliency`). See the [module docs](self).
#[derive(Clone, Debug)]
pub struct Saliency {
    params: SaliencyParams,
    sensor: SensorSize,
    /// Row length of `sae`: width plus a border of `ρ` on each side.
    stride: usize,
    /// Neighbourhood offsets from the window's top-left cell, with their Manhattan distance to
    /// the centre, sorted by distance (so a strict `>` picks the nearest of equal times).
    offsets: Vec<(usize, u32)>,
    /// Offset of the centre from the window's top-left cell.
    centre: usize,
    /// Last timestamp per pixel, `(w + 2ρ) × (h + 2ρ)`, border and untouched pixels `NEVER`.
    sae: Vec<i64>,
    /// `1 / (σ_t · σ_xy)`.
    inv_scale: f64,
    /// Current threshold.
    tau: f64,
    /// Multipliers of `τ` after a kept / dropped event (1 and 1 when fixed).
    up: f64,
    down: f64,
    stats: StageStats,
    outside_sensor: u64,
}

impl Saliency {
    /// A sampler for events from `sensor`; fails if `params` are out of range.
    pub fn new(sensor: SensorSize, params: SaliencyParams) -> Result<Self, ParamError> {
        params.validate()?;
        let rho = usize::from(params.radius);
        let stride = usize::from(sensor.width()) + 2 * rho;
        let rows = usize::from(sensor.height()) + 2 * rho;
        let side = 2 * rho + 1;
        let mut offsets: Vec<(usize, u32)> = (0..side * side)
            .map(|i| {
                let (dy, dx) = (i / side, i % side);
                (
                    dy * stride + dx,
                    (dy.abs_diff(rho) + dx.abs_diff(rho)) as u32,
                )
            })
            .collect();
        offsets.sort_by_key(|&(o, d)| (d, o));
        let (up, down) = match params.keep {
            Some(q) => (
                libm::exp(params.rate * (1.0 - q)),
                libm::exp(-params.rate * q),
            ),
            None => (1.0, 1.0),
        };
        let mut s = Saliency {
            params,
            sensor,
            stride,
            offsets,
            centre: rho * stride + rho,
            sae: vec![NEVER; stride * rows],
            inv_scale: 1.0 / (params.sigma_t.as_micros() as f64 * params.sigma_xy),
            tau: params.tau,
            up,
            down,
            stats: StageStats::default(),
            outside_sensor: 0,
        };
        s.reset();
        Ok(s)
    }

    /// Forgets all pixel history, returns `τ` to its initial value and clears the counts.
    pub fn reset(&mut self) {
        self.sae.fill(NEVER);
        self.tau = self.params.tau;
        self.stats = StageStats::default();
        self.outside_sensor = 0;
    }

    /// The parameters in use.
    pub fn params(&self) -> SaliencyParams {
        self.params
    }

    /// The sensor the sampler was built for.
    pub fn sensor(&self) -> SensorSize {
        self.sensor
    }

    /// The current threshold `τ` (fixed, or where the adaptation has brought it).
    pub fn tau(&self) -> f64 {
        self.tau
    }

    /// Events seen outside the sensor (filtered without touching the surface).
    pub fn outside_sensor(&self) -> u64 {
        self.outside_sensor
    }

    /// Scores one event against its predecessor and records its time.
    #[inline(always)]
    fn score(&mut self, e: &Event) -> f64 {
        let base = usize::from(e.y) * self.stride + usize::from(e.x);
        let window = &self.sae[base..];
        let (mut best_t, mut best_d) = (NEVER, 0u32);
        for &(o, d) in &self.offsets {
            let t = window[o];
            if t > best_t {
                best_t = t;
                best_d = d;
            }
        }
        self.sae[base + self.centre] = e.t.0;
        if best_t == NEVER {
            return f64::INFINITY;
        }
        let dt = e.t.0.saturating_sub(best_t) as f64;
        dt * f64::from(best_d) * self.inv_scale
    }

    #[inline(always)]
    fn sample(&mut self, e: &Event) -> bool {
        if e.x >= self.sensor.width() || e.y >= self.sensor.height() {
            self.outside_sensor += 1;
            return false;
        }
        let keep = self.score(e) > self.tau;
        if self.params.keep.is_some() {
            self.tau = (self.tau * if keep { self.up } else { self.down }).clamp(TAU_MIN, TAU_MAX);
        }
        keep
    }
}

impl Stage for Saliency {
    type In = Event;
    type Out = Event;

    fn process(&mut self, input: &[Event], out: &mut Vec<Event>) {
        out.reserve(input.len());
        let mut kept = 0usize;
        for e in input {
            if self.sample(e) {
                out.push(*e);
                kept += 1;
            }
        }
        self.stats.count_filter(input.len(), kept);
    }

    fn stats(&self) -> StageStats {
        self.stats
    }

    fn name(&self) -> &str {
        "saliency"
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::event::Timestamp;
    use crate::stage::run_to_end;

    fn ev(t: i64, x: u16, y: u16) -> Event {
        Event::new(Timestamp(t), x, y, true)
    }

    fn fixed(tau: f64) -> Saliency {
        Saliency::new(SensorSize::new(20, 20).unwrap(), SaliencyParams::fixed(tau)).unwrap()
    }

    #[test]
    fn the_first_event_of_a_neighbourhood_is_kept_and_repeats_are_dropped() {
        let mut s = fixed(0.0);
        let out = run_to_end(&mut s, &[ev(0, 5, 5), ev(10_000, 5, 5), ev(50_000, 5, 5)]);
        // Own pixel is the predecessor: distance 0, S = 0, not > 0.
        assert_eq!(out, [ev(0, 5, 5)]);
    }

    #[test]
    fn the_score_is_time_times_distance_over_the_scales() {
        // σ_t = 1000 µs, σ_xy = 1: a diagonal neighbour 1500 µs ago scores 1.5 · 2 = 3.
        for (tau, kept) in [(2.99, true), (3.01, false)] {
            let mut s = fixed(tau);
            let out = run_to_end(&mut s, &[ev(0, 5, 5), ev(1_500, 6, 6)]);
            assert_eq!(out.len(), 1 + usize::from(kept), "tau {tau}");
        }
        let p = SaliencyParams {
            sigma_t: TimeDelta(500),
            sigma_xy: 4.0,
            ..SaliencyParams::fixed(1.49)
        };
        // 1500 / 500 · 2 / 4 = 1.5 > 1.49.
        let mut s = Saliency::new(SensorSize::new(20, 20).unwrap(), p).unwrap();
        assert_eq!(run_to_end(&mut s, &[ev(0, 5, 5), ev(1_500, 6, 6)]).len(), 2);
    }

    #[test]
    fn the_most_recent_neighbour_is_the_predecessor_and_ties_go_to_the_nearest() {
        // (4,4) at 0, (6,5) at 100: predecessor of (5,5) at 1100 is (6,5), Δt 1000, d 1 → S = 1
        // (with (4,4) it would be 1.1 · 2 = 2.2).
        let mut s = fixed(0.99);
        let out = run_to_end(&mut s, &[ev(0, 4, 4), ev(100, 6, 5), ev(1_100, 5, 5)]);
        assert_eq!(out.len(), 3);
        let mut s = fixed(1.01);
        let out = run_to_end(&mut s, &[ev(0, 4, 4), ev(100, 6, 5), ev(1_100, 5, 5)]);
        assert_eq!(out.len(), 2);
        // Equal times at distance 2 and 1: the nearer one counts, S = 1 (not 2). (5,4) itself
        // follows (4,4) at Δt = 0: S = 0, dropped.
        for (tau, kept) in [(1.5, 1), (0.5, 2)] {
            let mut s = fixed(tau);
            let out = run_to_end(&mut s, &[ev(0, 4, 4), ev(0, 5, 4), ev(1_000, 5, 5)]);
            assert_eq!(out.len(), kept, "tau {tau}");
        }
    }

    #[test]
    fn neighbours_beyond_the_radius_and_the_sensor_do_not_count() {
        let mut s = fixed(1e9);
        // (7,5) is 2 columns away from (5,5): outside 3×3, so (5,5) has no predecessor: S = ∞.
        let out = run_to_end(
            &mut s,
            &[ev(0, 7, 5), ev(1, 5, 5), ev(2, 0, 0), ev(3, 19, 19)],
        );
        assert_eq!(out.len(), 4);
        let p = SaliencyParams {
            radius: 2,
            ..SaliencyParams::fixed(1e9)
        };
        let mut s = Saliency::new(SensorSize::new(20, 20).unwrap(), p).unwrap();
        assert_eq!(run_to_end(&mut s, &[ev(0, 7, 5), ev(1, 5, 5)]).len(), 1);
    }

    #[test]
    fn out_of_order_events_are_dropped_and_extreme_times_do_not_overflow() {
        let mut s = fixed(0.0);
        let out = run_to_end(
            &mut s,
            &[
                ev(i64::MAX, 5, 5),
                ev(0, 6, 5),
                ev(i64::MIN + 1, 8, 8),
                ev(i64::MAX, 9, 8),
            ],
        );
        assert_eq!(
            out,
            [
                ev(i64::MAX, 5, 5),
                ev(i64::MIN + 1, 8, 8),
                ev(i64::MAX, 9, 8)
            ]
        );
    }

    #[test]
    fn outside_events_touch_nothing_and_are_counted() {
        let mut s = fixed(0.0);
        let out = run_to_end(&mut s, &[ev(0, 20, 0), ev(1, 0, 20), ev(2, 1, 0)]);
        assert_eq!(out, [ev(2, 1, 0)]);
        assert_eq!(s.outside_sensor(), 2);
        assert_eq!(s.stats(), StageStats::new(3, 1, 2));
    }

    #[test]
    fn the_adaptive_threshold_moves_by_the_documented_factors() {
        let p = SaliencyParams {
            rate: 0.1,
            ..SaliencyParams::adaptive(0.25)
        };
        let mut s = Saliency::new(SensorSize::new(20, 20).unwrap(), p).unwrap();
        run_to_end(&mut s, &[ev(0, 5, 5)]); // kept (S = ∞)
        let after_keep = libm::exp(0.1 * 0.75);
        assert!((s.tau() - after_keep).abs() < 1e-12);
        run_to_end(&mut s, &[ev(1, 5, 5)]); // dropped (S = 0)
        assert!((s.tau() - after_keep * libm::exp(-0.1 * 0.25)).abs() < 1e-12);
    }

    #[test]
    fn rejects_out_of_range_parameters() {
        let sensor = SensorSize::DAVIS240;
        let d = SaliencyParams::default();
        let bad = [
            (
                SaliencyParams {
                    sigma_t: TimeDelta(0),
                    ..d
                },
                "sigma_t_us",
            ),
            (SaliencyParams { sigma_xy: 0.0, ..d }, "sigma_xy"),
            (
                SaliencyParams {
                    sigma_xy: f64::INFINITY,
                    ..d
                },
                "sigma_xy",
            ),
            (SaliencyParams { radius: 0, ..d }, "radius"),
            (SaliencyParams { radius: 8, ..d }, "radius"),
            (
                SaliencyParams {
                    keep: Some(0.0),
                    ..d
                },
                "keep",
            ),
            (
                SaliencyParams {
                    keep: Some(1.5),
                    ..d
                },
                "keep",
            ),
            (
                SaliencyParams {
                    keep: Some(f64::NAN),
                    ..d
                },
                "keep",
            ),
            (SaliencyParams { tau: 0.0, ..d }, "tau"),
            (SaliencyParams { rate: 0.0, ..d }, "rate"),
            (SaliencyParams { rate: 2.0, ..d }, "rate"),
            (SaliencyParams::fixed(-1.0), "tau"),
            (SaliencyParams::fixed(f64::NAN), "tau"),
        ];
        for (p, name) in bad {
            assert_eq!(Saliency::new(sensor, p).unwrap_err().param, name, "{p:?}");
        }
        Saliency::new(sensor, SaliencyParams::fixed(0.0)).unwrap();
        Saliency::new(sensor, SaliencyParams::adaptive(1.0)).unwrap();
    }

    #[test]
    fn reset_forgets_history_and_threshold() {
        let mut s =
            Saliency::new(SensorSize::new(20, 20).unwrap(), SaliencyParams::default()).unwrap();
        run_to_end(&mut s, &[ev(0, 5, 5), ev(1, 5, 5)]);
        s.reset();
        assert_eq!(s.tau(), 1.0);
        assert_eq!(run_to_end(&mut s, &[ev(2, 5, 5)]).len(), 1);
    }

    #[test]
    fn degenerate_sensors_keep_every_access_inside_the_surface() {
        for (w, h) in [(1, 1), (1, 9), (9, 1), (2, 2)] {
            let p = SaliencyParams {
                radius: RADIUS_MAX,
                ..SaliencyParams::default()
            };
            let mut s = Saliency::new(SensorSize::new(w, h).unwrap(), p).unwrap();
            let events: Vec<Event> = (0..50)
                .map(|i| ev(i * 100, (i as u16 * 3) % w, (i as u16 * 5) % h))
                .collect();
            run_to_end(&mut s, &events);
            assert_eq!(s.stats().items_in, 50);
        }
    }
}
