//! The published ASAP AUTO scheme (Tapia et al., ICRA 2020 workshop; paper 002 §III): its
//! parameters and state — the size law and the γ interpolation. The formulas and the two
//! defects fixed are in the [parent module's docs](super).

use std::time::Duration;

use crate::event::Timestamp;

/// Parameters of the published ASAP AUTO scheme (defaults from its reference code).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AsapParams {
    /// Lower clamp of the feedback processing time, seconds (1 ms).
    pub t_min: f64,
    /// Upper clamp of the feedback processing time, seconds (9 ms).
    pub t_max: f64,
    /// Smallest packet, kept events (1000).
    pub s_min: usize,
    /// Largest packet, kept events (8000).
    pub s_max: usize,
    /// Steepness κ of the size law (5).
    pub kappa: f64,
    /// Lowest keep probability (0.2).
    pub g_min: f64,
    /// Highest keep probability (0.8).
    pub g_max: f64,
    /// Seed of the thinning generator.
    pub seed: u64,
}

impl Default for AsapParams {
    fn default() -> Self {
        AsapParams {
            t_min: 1e-3,
            t_max: 9e-3,
            s_min: 1000,
            s_max: 8000,
            kappa: 5.0,
            g_min: 0.2,
            g_max: 0.8,
            seed: 0,
        }
    }
}

/// Mutable state of the ASAP scheme.
#[derive(Clone, Debug)]
pub(super) struct AsapState {
    /// Kept events in the next packet (the size law's output).
    pub(super) size: usize,
    /// Upper bound on γ from the last processing time.
    pub(super) gamma_max: f64,
    /// Keep probability of the next packet.
    pub(super) gamma: f64,
    /// Tracked minimum and maximum input rate (events per second of event time).
    pub(super) rate_min: f64,
    pub(super) rate_max: f64,
    /// `A` and `B` of the size law.
    scale: f64,
    offset: f64,
}

impl AsapState {
    /// The scheme before any feedback: `s_min` events kept with probability `g_max`.
    pub(super) fn new(p: AsapParams) -> Self {
        let phi = |t: f64| libm::atan(p.kappa * libm::log(t));
        let scale = (p.s_max - p.s_min) as f64 / (phi(p.t_max) - phi(p.t_min));
        let offset = p.s_max as f64 - scale * phi(p.t_max);
        AsapState {
            size: p.s_min,
            gamma_max: p.g_max,
            gamma: p.g_max,
            rate_min: f64::NAN,
            rate_max: f64::NAN,
            scale,
            offset,
        }
    }

    /// The size law and `γ_max` from the processing time `busy` of the last packet.
    pub(super) fn feedback(&mut self, p: AsapParams, busy: Duration) {
        let t = busy.as_secs_f64().clamp(p.t_min, p.t_max);
        let size = self.scale * libm::atan(p.kappa * libm::log(t)) + self.offset;
        self.size = (size.round() as usize).clamp(p.s_min, p.s_max);
        self.gamma_max = p.g_max - (t - p.t_min) / (p.t_max - p.t_min) * (p.g_max - p.g_min);
    }

    /// ASAP's outer loop after a packet of `n` input events spanning `first..=last`: update the
    /// rate trackers (decaying towards the rate, never past it) and interpolate γ for the next
    /// packet between `γ_max` (rate at its minimum) and `g_min` (at its maximum).
    pub(super) fn after_packet(
        &mut self,
        p: AsapParams,
        n: usize,
        first: Timestamp,
        last: Timestamp,
    ) {
        let span = (last - first).as_secs_f64();
        if span <= 0.0 {
            return;
        }
        let rate = n as f64 / span;
        if self.rate_max.is_nan() {
            self.rate_max = rate;
            self.rate_min = rate;
        }
        self.rate_max = rate.max(0.99 * self.rate_max);
        self.rate_min = rate.min(self.rate_min / 0.99);
        let ratio = if self.rate_max > self.rate_min {
            (rate - self.rate_min) / (self.rate_max - self.rate_min)
        } else {
            0.0
        };
        self.gamma = self.gamma_max - ratio * (self.gamma_max - p.g_min);
    }
}
