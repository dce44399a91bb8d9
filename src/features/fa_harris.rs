//! FA-Harris: fast asynchronous Harris corners for event cameras (Li, Shi, Zhang, Li & Li,
//! IROS 2019), exactly as its public reference (`fa_harris_detector.cc`, github
//! ruoxianglee/FA-Harris) computes it, so that the output is the same corner set event for event
//! (checked by `scripts/check_corners_against_reference.py`, which builds the reference). It is
//! the corner detector of paper 002 (§IV, Algorithm 1, line 2).
//!
//! For each event, in this order:
//!
//! 1. **Border**: an event with `x < 4`, `x ≥ W − 4`, `y < 4` or `y ≥ H − 4` is not a corner and
//!    touches no state at all (the reference returns before its filter).
//! 2. **Filter** ([`RefractoryFilter`], 50 ms): passes if `t > t_last_same + 50 ms` (strictly) or
//!    `t_last_opposite > t_last_same`; `t_last_same` is updated for every event that reaches it;
//!    the same-polarity SAE is written only for passing events. All maps start at 0, so an event
//!    at a fresh pixel before `t = 50 ms` does not pass.
//! 3. **Candidate** ([`CircleOffsets::is_candidate`]): the Arc* test on the same-polarity SAE,
//!    circles r = 3 (newest arc in `[3, 6] ∪ [10, 13]`) and r = 4 (`[4, 8] ∪ [12, 16]`).
//! 4. **Refinement** on the 9×9 same-polarity patch around the event: fewer than 25 pixels with
//!    SAE > 0 → rejected; otherwise the 25 newest pixels are set to 1, the rest 0 — ties between
//!    equal timestamps go to the pixel first in scan order (`dx` from −4 to 4 outer, `dy` from
//!    −4 to 4 inner), i.e. a stable sort by descending time (the reference calls `std::sort`,
//!    whose order among ties is unspecified; the harness runs it with `std::stable_sort`, see
//!    the script). Gradients over the 5×5 interior with the kernel
//!    `G = [1 4 6 4 1]ᵀ·[1 2 0 −2 −1] / 12` (normalised by its maximum) and its transpose, a
//!    structure tensor weighted by the 5×5 Gaussian σ = 1 normalised to sum 1, and the score
//!    `R = a·d − b² − 0.04·(a + d)²`; a corner if `R > 8.0`.
//!
//! The sensor size comes from the configuration (the reference hard-codes 240×180).
//!
//! # Speed without changing a decision
//!
//! The binary patch makes the gradients exact small integers times 1/12, so they are computed in
//! integers (separably) and the score from them in `f64`. That differs from the reference's
//! floating-point sum order by far less than 1e-9 (|gradient| ≤ 8, 25 terms: the accumulated
//! rounding is below 1e-13 in the gradients and below 1e-10 in `R`), so whenever the fast score
//! is more than [`EXACT_MARGIN`] from the threshold its decision is the reference's. Otherwise
//! the score is recomputed in the reference's own order of operations ([`reference_score`]) and
//! that decides. Selection of the 25 newest uses an O(81) select, not a sort.
//!
//! Events off the sensor (which validated input does not contain) are counted in
//! [`FaHarris::outside_sensor`] and are not corners.

use alloc::vec::Vec;

use super::arc::CircleOffsets;
use super::sae::{PolaritySurfaces, RefractoryFilter};
use crate::event::{Event, SensorSize, TimeDelta};
use crate::params::ParamError;
use crate::stage::{Stage, StageStats};

/// Half-size of the refinement patch (9×9) and width of the border band.
pub const WINDOW: i32 = 4;
/// Pixels of the patch set to 1 (the newest).
pub const LATEST: usize = 25;
/// Side of the patch.
const SIDE: usize = 9;
/// Side of the gradient and tensor grid: `2·WINDOW + 2 − kernel = 5`.
const GRID: usize = 5;
/// Smoothing row of the kernel (binomial, `Sx` in the reference).
const S: [i32; 5] = [1, 4, 6, 4, 1];
/// Derivative row of the kernel (`Dx` in the reference).
const D: [i32; 5] = [1, 2, 0, -2, -1];
/// The kernel's maximum, by which the reference normalises it.
const KERNEL_MAX: f64 = 12.0;
/// Distance from the threshold within which the score is recomputed in the reference's order.
pub const EXACT_MARGIN: f64 = 1e-6;

/// Parameters of [`FaHarris`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FaHarrisParams {
    /// Window of the same-polarity filter. Spec name `filter_us`; default 50 000 µs (the
    /// reference's `filter_threshold_ = 0.050` s). Must be ≥ 0.
    pub filter: TimeDelta,
    /// Harris score threshold: a corner if `R > threshold`. Spec name `threshold`; default 8.0
    /// (the reference's `harris_threshold_`). Must be finite.
    pub threshold: f64,
}

impl Default for FaHarrisParams {
    fn default() -> Self {
        FaHarrisParams {
            filter: TimeDelta::from_millis(50),
            threshold: 8.0,
        }
    }
}

impl FaHarrisParams {
    /// Checks the ranges documented on each field.
    pub fn validate(&self) -> Result<(), ParamError> {
        if self.filter.as_micros() < 0 {
            return Err(ParamError::new(
                "fa_harris",
                "filter_us",
                self.filter.as_micros(),
                ">= 0",
            ));
        }
        if !self.threshold.is_finite() {
            return Err(ParamError::new(
                "fa_harris",
                "threshold",
                self.threshold,
                "finite",
            ));
        }
        Ok(())
    }
}

/// The kernels of the refinement, built as the reference builds them.
#[derive(Clone, Debug, PartialEq)]
pub struct HarrisKernels {
    /// `G[kx][ky] = S[kx]·D[ky] / 12` (the reference's `Gx_`).
    pub gradient: [[f64; GRID]; GRID],
    /// The 5×5 Gaussian σ = 1, normalised to sum 1 (the reference's `h_`), indexed `[x][y]`.
    pub gaussian: [[f64; GRID]; GRID],
}

impl HarrisKernels {
    /// The kernels, computed in the reference's order of operations: `A·exp(−(x² + y²)/2)` with
    /// `A = 1/(2π)`, divided by their sum taken in the order Eigen's SSE2 reduction takes it over
    /// the column-major 5×5 matrix (two two-lane accumulators over elements 0..24, then the
    /// lanes, then element 24).
    pub fn new() -> Self {
        let mut gradient = [[0.0; GRID]; GRID];
        for (kx, row) in gradient.iter_mut().enumerate() {
            for (ky, g) in row.iter_mut().enumerate() {
                *g = f64::from(S[kx] * D[ky]) / KERNEL_MAX;
            }
        }
        let a = 1.0 / (2.0 * core::f64::consts::PI);
        let mut gaussian = [[0.0; GRID]; GRID];
        let l2 = (GRID / 2) as i32;
        for x in -l2..=l2 {
            for y in -l2..=l2 {
                let e = f64::from(-(x * x + y * y)) / 2.0;
                gaussian[(l2 + x) as usize][(l2 + y) as usize] = a * libm::exp(e);
            }
        }
        // Column-major order of Eigen's MatrixXd h_(row = x, col = y): element k is
        // h_(k % 5, k / 5).
        let m = |k: usize| gaussian[k % GRID][k / GRID];
        let (mut r0, mut r1) = ([m(0), m(1)], [m(2), m(3)]);
        let mut k = 4;
        while k + 4 <= 24 {
            r0 = [r0[0] + m(k), r0[1] + m(k + 1)];
            r1 = [r1[0] + m(k + 2), r1[1] + m(k + 3)];
            k += 4;
        }
        let r = [r0[0] + r1[0], r0[1] + r1[1]];
        let sum = (r[0] + r[1]) + m(24);
        for row in &mut gaussian {
            for g in row.iter_mut() {
                *g /= sum;
            }
        }
        HarrisKernels { gradient, gaussian }
    }
}

impl Default for HarrisKernels {
    fn default() -> Self {
        Self::new()
    }
}

/// The Harris score of a binary 9×9 patch (`patch[x][y]`, 1 for the newest pixels) in the
/// reference's exact order of floating-point operations (`getHarrisScore`).
pub fn reference_score(patch: &[[u8; SIDE]; SIDE], k: &HarrisKernels) -> f64 {
    let mut dx = [[0.0f64; GRID]; GRID];
    let mut dy = [[0.0f64; GRID]; GRID];
    for x in 0..GRID {
        for y in 0..GRID {
            for kx in 0..GRID {
                for ky in 0..GRID {
                    let p = f64::from(patch[x + kx][y + ky]);
                    dx[x][y] += p * k.gradient[kx][ky];
                    dy[x][y] += p * k.gradient[ky][kx];
                }
            }
        }
    }
    let (mut a, mut b, mut d) = (0.0, 0.0, 0.0);
    for x in 0..GRID {
        for y in 0..GRID {
            let h = k.gaussian[x][y];
            a += h * dx[x][y] * dx[x][y];
            b += h * dx[x][y] * dy[x][y];
            d += h * dy[x][y] * dy[x][y];
        }
    }
    a * d - b * b - 0.04 * (a + d) * (a + d)
}

/// The same score from exact integer gradients (`12·gradient`), in any order: within far less
/// than [`EXACT_MARGIN`] of [`reference_score`].
pub fn fast_score(patch: &[[u8; SIDE]; SIDE], k: &HarrisKernels) -> f64 {
    // Along y (the second index): with D for dx, with S for dy.
    let mut rd = [[0i32; GRID]; SIDE];
    let mut rs = [[0i32; GRID]; SIDE];
    for px in 0..SIDE {
        let row = &patch[px];
        for y in 0..GRID {
            let mut sd = 0;
            let mut ss = 0;
            for j in 0..GRID {
                let p = i32::from(row[y + j]);
                sd += p * D[j];
                ss += p * S[j];
            }
            rd[px][y] = sd;
            rs[px][y] = ss;
        }
    }
    let (mut a, mut b, mut d) = (0.0, 0.0, 0.0);
    for x in 0..GRID {
        for y in 0..GRID {
            let mut gx = 0;
            let mut gy = 0;
            for i in 0..GRID {
                gx += S[i] * rd[x + i][y];
                gy += D[i] * rs[x + i][y];
            }
            let h = k.gaussian[x][y];
            let (gx, gy) = (f64::from(gx), f64::from(gy));
            a += h * gx * gx;
            b += h * gx * gy;
            d += h * gy * gy;
        }
    }
    let s = 1.0 / (KERNEL_MAX * KERNEL_MAX);
    let (a, b, d) = (a * s, b * s, d * s);
    a * d - b * b - 0.04 * (a + d) * (a + d)
}

/// Counts of what became of the events an FA-Harris or Arc* detector saw.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CornerCounts {
    /// Events within 4 pixels of the border.
    pub border: u64,
    /// Events blocked by the 50 ms same-polarity filter.
    pub refractory: u64,
    /// Events that passed the filter but failed the circle test.
    pub not_candidate: u64,
    /// Candidates rejected by the Harris refinement (FA-Harris only).
    pub refined_out: u64,
    /// Corners.
    pub corners: u64,
    /// Refinements decided by the reference-order score (near the threshold).
    pub exact_rescores: u64,
    /// Events off the sensor.
    pub outside_sensor: u64,
}

/// The FA-Harris corner detector (spec name `fa_harris`); as a stage, a filter that keeps the
/// events it flags as corners. See the [module docs](self).
#[derive(Clone, Debug)]
pub struct FaHarris {
    params: FaHarrisParams,
    sensor: SensorSize,
    sae: PolaritySurfaces,
    filter: RefractoryFilter,
    circles: CircleOffsets,
    kernels: HarrisKernels,
    counts: CornerCounts,
    stats: StageStats,
}

impl FaHarris {
    /// A detector for events from `sensor`; fails if `params` are out of range.
    pub fn new(sensor: SensorSize, params: FaHarrisParams) -> Result<Self, ParamError> {
        params.validate()?;
        Ok(FaHarris {
            params,
            sensor,
            sae: PolaritySurfaces::new(sensor),
            filter: RefractoryFilter::new(sensor, params.filter.as_micros()),
            circles: CircleOffsets::new(usize::from(sensor.width())),
            kernels: HarrisKernels::new(),
            counts: CornerCounts::default(),
            stats: StageStats::default(),
        })
    }

    /// The parameters in use.
    pub fn params(&self) -> FaHarrisParams {
        self.params
    }

    /// The sensor the detector was built for.
    pub fn sensor(&self) -> SensorSize {
        self.sensor
    }

    /// What became of the events so far.
    pub fn counts(&self) -> CornerCounts {
        self.counts
    }

    /// Events seen off the sensor.
    pub fn outside_sensor(&self) -> u64 {
        self.counts.outside_sensor
    }

    /// The surfaces of active events (written by events that passed the filter).
    pub fn surfaces(&self) -> &PolaritySurfaces {
        &self.sae
    }

    /// Forgets all history and counts.
    pub fn reset(&mut self) {
        self.sae.reset();
        self.filter.reset();
        self.counts = CornerCounts::default();
        self.stats = StageStats::default();
    }

    /// Processes one event: `true` if it is a corner.
    #[inline]
    pub fn is_corner(&mut self, e: &Event) -> bool {
        let (w, h) = (
            i32::from(self.sensor.width()),
            i32::from(self.sensor.height()),
        );
        let (x, y) = (i32::from(e.x), i32::from(e.y));
        if x >= w || y >= h {
            self.counts.outside_sensor += 1;
            return false;
        }
        if x < WINDOW || x >= w - WINDOW || y < WINDOW || y >= h - WINDOW {
            self.counts.border += 1;
            return false;
        }
        let i = self.sensor.index(e.x, e.y);
        if !self.filter.pass(i, e.t.0, e.polarity, &mut self.sae) {
            self.counts.refractory += 1;
            return false;
        }
        let plane = self.sae.plane(e.polarity);
        if !self.circles.is_candidate(plane, i) {
            self.counts.not_candidate += 1;
            return false;
        }
        let Some(patch) = newest_patch(plane, usize::from(self.sensor.width()), i) else {
            self.counts.refined_out += 1;
            return false;
        };
        let threshold = self.params.threshold;
        let fast = fast_score(&patch, &self.kernels);
        let corner = if (fast - threshold).abs() > EXACT_MARGIN {
            fast > threshold
        } else {
            self.counts.exact_rescores += 1;
            reference_score(&patch, &self.kernels) > threshold
        };
        if corner {
            self.counts.corners += 1;
        } else {
            self.counts.refined_out += 1;
        }
        corner
    }
}

/// The binary patch of the 25 newest pixels (SAE > 0) of the 9×9 window around `centre`, or
/// `None` if fewer than 25 pixels have SAE > 0. Ties at the 25th place go to the pixel first in
/// scan order (`dx` outer, `dy` inner). `patch[dx + 4][dy + 4]`.
pub fn newest_patch(plane: &[i64], stride: usize, centre: usize) -> Option<[[u8; SIDE]; SIDE]> {
    let mut values = [0i64; SIDE * SIDE];
    let mut positive = [0i64; SIDE * SIDE];
    let mut n = 0;
    let base = centre - 4 * stride - 4;
    for dx in 0..SIDE {
        for dy in 0..SIDE {
            let t = plane[base + dy * stride + dx];
            values[dx * SIDE + dy] = t;
            positive[n] = t;
            n += usize::from(t > 0);
        }
    }
    if n < LATEST {
        return None;
    }
    let mut patch = [[0u8; SIDE]; SIDE];
    if n == LATEST {
        for (s, &t) in values.iter().enumerate() {
            patch[s / SIDE][s % SIDE] = u8::from(t > 0);
        }
        return Some(patch);
    }
    // The 25th newest value T: everything newer is in, and the first `need` equal to T.
    let (_, &mut cut, _) = positive[..n].select_nth_unstable_by(LATEST - 1, |a, b| b.cmp(a));
    let newer = values.iter().filter(|&&t| t > cut).count();
    let mut need = LATEST - newer;
    for (s, &t) in values.iter().enumerate() {
        let take_tie = t == cut && need > 0;
        need -= usize::from(take_tie);
        patch[s / SIDE][s % SIDE] = u8::from(t > cut || take_tie);
    }
    Some(patch)
}

impl Stage for FaHarris {
    type In = Event;
    type Out = Event;

    fn process(&mut self, input: &[Event], out: &mut Vec<Event>) {
        let before = out.len();
        for e in input {
            if self.is_corner(e) {
                out.push(*e);
            }
        }
        self.stats.count_filter(input.len(), out.len() - before);
    }

    fn stats(&self) -> StageStats {
        self.stats
    }

    fn name(&self) -> &str {
        "fa_harris"
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::event::Timestamp;
    use crate::rng::SeededRng;

    #[test]
    fn kernels_are_the_references() {
        let k = HarrisKernels::new();
        assert_eq!(k.gradient[2][1], 1.0); // 6·2/12
        assert_eq!(k.gradient[0][0], 1.0 / 12.0);
        assert_eq!(k.gradient[1][4], -4.0 / 12.0);
        let sum: f64 = k.gaussian.iter().flatten().sum();
        assert!((sum - 1.0).abs() < 1e-15);
        assert!(k.gaussian[2][2] > k.gaussian[1][2] && k.gaussian[1][2] > k.gaussian[1][1]);
        // Bit patterns printed by the C++ reference built by
        // scripts/check_corners_against_reference.py (its `--print-kernels`).
        assert_eq!(
            k.gaussian[2][2].to_bits(),
            0x3fc4_bfc9_06c2_a8ec_u64,
            "centre"
        );
        assert_eq!(
            k.gaussian[0][0].to_bits(),
            0x3f68_527a_ba21_2071_u64,
            "corner"
        );
    }

    fn random_patch(rng: &mut SeededRng) -> [[u8; SIDE]; SIDE] {
        let mut p = [[0u8; SIDE]; SIDE];
        let mut placed = 0;
        // Corner-like clumps and scattered pixels, 25 ones.
        let (cx, cy) = (rng.below(9) as i32, rng.below(9) as i32);
        while placed < LATEST {
            let (x, y) = if rng.chance(0.7) {
                (
                    (cx + rng.below(5) as i32 - 2).clamp(0, 8),
                    (cy + rng.below(5) as i32 - 2).clamp(0, 8),
                )
            } else {
                (rng.below(9) as i32, rng.below(9) as i32)
            };
            let cell = &mut p[x as usize][y as usize];
            if *cell == 0 {
                *cell = 1;
                placed += 1;
            }
        }
        p
    }

    #[test]
    fn fast_score_is_within_the_margin_of_the_reference_order() {
        let k = HarrisKernels::new();
        let mut rng = SeededRng::new(3);
        let mut worst: f64 = 0.0;
        for _ in 0..20_000 {
            let p = random_patch(&mut rng);
            let d = (fast_score(&p, &k) - reference_score(&p, &k)).abs();
            worst = worst.max(d);
        }
        assert!(worst < EXACT_MARGIN * 1e-3, "{worst}");
    }

    #[test]
    fn newest_patch_breaks_ties_by_scan_order() {
        let stride = 9;
        let centre = 4 * stride + 4;
        // 30 pixels at the same time 5: the first 25 in scan order (dx outer, dy inner) win.
        let mut plane = alloc::vec![0i64; 81];
        let mut order = Vec::new();
        for dx in 0..9 {
            for dy in 0..9 {
                order.push((dx, dy));
            }
        }
        for &(dx, dy) in order.iter().rev().take(30) {
            plane[dy * stride + dx] = 5;
        }
        let p = newest_patch(&plane, stride, centre).unwrap();
        let chosen: Vec<(usize, usize)> = order
            .iter()
            .copied()
            .filter(|&(dx, dy)| p[dx][dy] == 1)
            .collect();
        assert_eq!(chosen.len(), 25);
        assert_eq!(chosen, order[81 - 30..81 - 5].to_vec());
        // A newer pixel always wins over the ties.
        plane[0] = 6;
        let p = newest_patch(&plane, stride, centre).unwrap();
        assert_eq!(p[0][0], 1);
        assert_eq!(p.iter().flatten().filter(|&&b| b == 1).count(), 25);
        // Fewer than 25 positive pixels: rejected.
        let mut sparse = alloc::vec![0i64; 81];
        sparse[..24].fill(3);
        assert!(newest_patch(&sparse, stride, centre).is_none());
    }

    #[test]
    fn border_events_touch_no_state() {
        let sensor = SensorSize::new(20, 20).unwrap();
        let mut d = FaHarris::new(sensor, FaHarrisParams::default()).unwrap();
        for (x, y) in [(3, 10), (16, 10), (10, 3), (10, 16), (0, 0), (19, 19)] {
            assert!(!d.is_corner(&Event::new(Timestamp(100_000), x, y, true)));
        }
        assert_eq!(d.counts().border, 6);
        assert!(d.surfaces().plane(true).iter().all(|&t| t == 0));
        // An event just inside reaches the filter and, after 50 ms, the SAE.
        assert!(!d.is_corner(&Event::new(Timestamp(100_000), 4, 15, true)));
        assert_eq!(d.surfaces().get(true, 4, 15), Some(Timestamp(100_000)));
        assert!(!d.is_corner(&Event::new(Timestamp(100_000), 40, 15, true)));
        assert_eq!(d.outside_sensor(), 1);
    }

    #[test]
    fn an_l_shaped_moving_corner_is_detected_and_a_straight_edge_is_not() {
        // A bright square's corner sweeping diagonally leaves a corner-shaped SAE.
        let sensor = SensorSize::new(64, 64).unwrap();
        let mut corners_of_corner = 0;
        let mut d = FaHarris::new(sensor, FaHarrisParams::default()).unwrap();
        let mut t = 100_000;
        for step in 0..20u16 {
            // The square occupies x ≤ 20 + step, y ≤ 20 + step: new pixels on its two edges.
            let edge = 20 + step;
            for k in 10..=edge {
                for e in [
                    Event::new(Timestamp(t), edge, k, true),
                    Event::new(Timestamp(t), k, edge, true),
                ] {
                    if d.is_corner(&e) && (i32::from(e.x) - i32::from(e.y)).abs() <= 2 {
                        corners_of_corner += 1;
                    }
                }
                t += 10;
            }
            t += 1_000;
        }
        assert!(corners_of_corner > 0, "{:?}", d.counts());
        let mut d = FaHarris::new(sensor, FaHarrisParams::default()).unwrap();
        let mut t = 100_000;
        let mut edge_corners = 0;
        for step in 0..30u16 {
            for y in 5..59 {
                edge_corners +=
                    usize::from(d.is_corner(&Event::new(Timestamp(t), 10 + step, y, true)));
                t += 10;
            }
        }
        // Only where the edge ends (its two tips) can corners appear.
        assert!(edge_corners < 30 * 54 / 20, "{edge_corners}");
    }
}
