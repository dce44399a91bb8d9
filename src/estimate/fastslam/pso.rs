//! PSO-based sampling with GA crossover and mutation — paper 003, §4.1 (Eqs. 8–20).
//!
//! After FastSLAM 2.0 has drawn every particle's pose from its proposal, the particle set
//! `{s_i, w_i}` is improved while it is degenerate:
//!
//! 1. **Weights** (Eq. 10): `w_i ∝ w_i^{t−1} · p(z_t | s_i, m_i)`, the likelihood of this step's
//!    observations of mapped landmarks at the particle's pose given its map,
//!    `Π_j N(z_j; g(s_i, μ_j), G_θ Σ_j G_θᵀ + R)`.
//! 2. **Stop test** (Eq. 20): the loop ends once `N_eff = 1 / Σ w_i² ≥ bound·N` (bound ½ by
//!    default), checked before every pass — a healthy set is left as drawn — or after
//!    [`PsoParams::max_iterations`] passes (the paper gives no cap; one is needed to bound the
//!    cost of a step).
//! 3. **Velocity and position** (Eqs. 8–9), per pose dimension with `r1, r2 ~ U[0, 1]`:
//!    `V_i ← ω [V_i + c1 r1 (S_pbest,i − s_i) + c2 r2 (S_gbest − s_i)]`, `s_i ← s_i + V_i`,
//!    with Clerc's constriction `ω = 2α / |2 − φ − √(φ² − 4φ)|`, `φ = c1 + c2`; with the
//!    paper's `c1 = c2 = 2`, `φ = 4` and `ω = α`. `α` decreases linearly from
//!    [`PsoParams::alpha_start`] (0.6) to [`PsoParams::alpha_end`] (0.4) over the passes of a
//!    step (the paper: "dynamically decremented", `0.4 ≤ α ≤ 0.6`). `S_gbest` is the pose with
//!    the largest weight in the set now; `S_pbest,i` is the best pose slot `i` has held in
//!    this step — its proposal draw, a better PSO move, or the `S_new` that replaced it (the
//!    paper: "the particle `S_new` is as `S_pbest`"). Velocities start at zero every step.
//!    Heading differences are wrapped to `[-π, π)`. Moved particles are re-weighted by Eq. 10.
//!    The first pass moves every particle ("after all the particles are updated"), later
//!    passes move the particles replaced in the previous pass ("the new particle set
//!    `{S_m}` will be used into Eq. (8)").
//! 4. **Separation** (§4.1.2, Eq. 11): `L` = particles with `w ≥ w̄`, `M` = those below, with
//!    `w̄ = (1/N) Σ w_i`.
//! 5. **Crossover, mutation, new particle** (Eqs. 12–18): every `S_m ∈ M` is paired with a
//!    random `S_l ∈ L`; crossover `S_pc = α S_l + (1 − α) S_m` (12), mutation
//!    `S_pm = (1 − w_l/w̄) S_m` (13), `S_new = (S_pc + S_pm)/2` (14), i.e.
//!    `S_new = ½ [α S_l + (2 − α − w_l/w̄) S_m]` (15), which replaces `S_m`.
//! 6. **Its weight** (Eq. 19): `w_new = ½ [α w_l + (2 − α − w_l/w̄) w_m]`.
//!
//! ## Where the printed equations need a reading
//!
//! The coefficients of Eq. (15), `a = α/2` on `S_l` and `b = (2 − α − w_l/w̄)/2` on `S_m`, sum
//! to `1 − w_l/(2w̄) < 1`: applied literally to absolute poses they would pull every new
//! particle towards the world origin (a robot at (40, 40) m would be replaced by one near
//! (20, 20) m). The paper's own Eqs. (17)–(18) state the intent — with `α, β` positive and
//! normalised, `S_new` lies between `S_l` and `S_m` — and Eq. (19)'s remark
//! `w_m ≤ w_new ≤ w_l` holds only for such a convex combination. This implementation therefore
//! uses the paper's coefficients normalised to sum to one, `λ = a/(a + b)`:
//! `S_new = S_m + λ (S_l − S_m)` and `w_new = λ w_l + (1 − λ) w_m`. The better `S_l` is than
//! the mean, the closer `S_new` moves to it (`λ = α` at `w_l = w̄`); when `b ≤ 0`
//! (`w_l ≥ (2 − α) w̄`), `λ = 1` and `S_new = S_l`. The new particle keeps the map of the
//! particle it replaces (the paper's particles are poses; it replaces `S_m`'s pose).

use alloc::vec::Vec;

use nalgebra::Vector3;

use super::model::wrap_angle;
use super::resample::{effective_sample_size, normalise_log_weights};
use crate::rng::SeededRng;

/// Parameters of the PSO/GA sampling (paper 003, §4.1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PsoParams {
    /// Acceleration towards the particle's own best pose (paper: 2).
    pub c1: f64,
    /// Acceleration towards the best pose of the set (paper: 2).
    pub c2: f64,
    /// `α` in the first pass of a step (paper: `α ≤ 0.6`).
    pub alpha_start: f64,
    /// `α` in the last possible pass (paper: `α ≥ 0.4`).
    pub alpha_end: f64,
    /// Passes per step at most (not in the paper; bounds the cost of a step).
    pub max_iterations: usize,
    /// The loop stops once `N_eff ≥ neff_bound · N` (Eq. 20: ½).
    pub neff_bound: f64,
}

impl Default for PsoParams {
    fn default() -> Self {
        PsoParams {
            c1: 2.0,
            c2: 2.0,
            alpha_start: 0.6,
            alpha_end: 0.4,
            max_iterations: 5,
            neff_bound: 0.5,
        }
    }
}

impl PsoParams {
    /// `α` of pass `k` (0-based): linear from `alpha_start` to `alpha_end`.
    pub fn alpha(&self, k: usize) -> f64 {
        if self.max_iterations <= 1 {
            return self.alpha_start;
        }
        let f = k.min(self.max_iterations - 1) as f64 / (self.max_iterations - 1) as f64;
        self.alpha_start + (self.alpha_end - self.alpha_start) * f
    }

    /// Clerc's constriction `ω = 2α / |2 − φ − √(φ² − 4φ)|`, `φ = c1 + c2` (the modulus of the
    /// complex root for `φ < 4`, which makes `ω = α` for every `φ ≤ 4`).
    pub fn omega(&self, alpha: f64) -> f64 {
        let phi = self.c1 + self.c2;
        let disc = phi * phi - 4.0 * phi;
        let denom = if disc >= 0.0 {
            libm::fabs(2.0 - phi - libm::sqrt(disc))
        } else {
            // |(2 − φ) − i√(4φ − φ²)| = √((2 − φ)² + 4φ − φ²) = 2.
            2.0
        };
        2.0 * alpha / denom
    }

    pub(crate) fn check(&self) -> Result<(), (&'static str, f64, &'static str)> {
        let finite_nonneg = |v: f64| v.is_finite() && v >= 0.0;
        if !finite_nonneg(self.c1) {
            return Err(("pso.c1", self.c1, ">= 0"));
        }
        if !finite_nonneg(self.c2) {
            return Err(("pso.c2", self.c2, ">= 0"));
        }
        for (name, a) in [
            ("pso.alpha_start", self.alpha_start),
            ("pso.alpha_end", self.alpha_end),
        ] {
            if !(a > 0.0 && a < 1.0) {
                return Err((name, a, "in (0, 1)"));
            }
        }
        if self.max_iterations == 0 {
            return Err(("pso.max_iterations", 0.0, ">= 1"));
        }
        if !(self.neff_bound > 0.0 && self.neff_bound <= 1.0) {
            return Err(("pso.neff_bound", self.neff_bound, "in (0, 1]"));
        }
        Ok(())
    }
}

/// `a − b` with the heading component wrapped.
#[inline]
fn pose_diff(a: &Vector3<f64>, b: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(a[0] - b[0], a[1] - b[1], wrap_angle(a[2] - b[2]))
}

/// The new particle of Eqs. (12)–(19) as read in the [module docs](self): the pose and the
/// (normalised-scale) weight of `S_new` from `S_l` (weight `w_l ≥ w̄`) and `S_m` (`w_m`).
pub fn crossover_mutation(
    s_l: &Vector3<f64>,
    w_l: f64,
    s_m: &Vector3<f64>,
    w_m: f64,
    w_mean: f64,
    alpha: f64,
) -> (Vector3<f64>, f64) {
    let a = 0.5 * alpha;
    let b = 0.5 * (2.0 - alpha - w_l / w_mean);
    let lambda = if b > 0.0 { a / (a + b) } else { 1.0 };
    let mut s = s_m + pose_diff(s_l, s_m) * lambda;
    s[2] = wrap_angle(s[2]);
    (s, lambda * w_l + (1.0 - lambda) * w_m)
}

/// What one step of PSO/GA sampling did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PsoOutcome {
    /// Passes of the loop (0 if the set was healthy as drawn).
    pub iterations: u32,
    /// Particles replaced by a new particle.
    pub replacements: u32,
}

/// Reusable buffers of [`pso_ga_sampling`].
#[derive(Clone, Debug, Default)]
pub(crate) struct PsoScratch {
    velocity: Vec<Vector3<f64>>,
    pbest: Vec<Vector3<f64>>,
    pbest_lw: Vec<f64>,
    weights: Vec<f64>,
    movers: Vec<usize>,
    next_movers: Vec<usize>,
    above: Vec<usize>,
}

/// Runs §4.1 on a drawn particle set: `poses` are moved and replaced in place, `log_weights`
/// receive the final log-weights; `prior_log_weights` are the weights before this step and
/// `log_likelihood(i, pose)` is `ln p(z_t | pose, m_i)` of particle `i`'s map (Eq. 10).
pub(crate) fn pso_ga_sampling(
    poses: &mut [Vector3<f64>],
    log_weights: &mut [f64],
    prior_log_weights: &[f64],
    mut log_likelihood: impl FnMut(usize, &Vector3<f64>) -> f64,
    params: &PsoParams,
    rng: &mut SeededRng,
    scratch: &mut PsoScratch,
) -> PsoOutcome {
    let n = poses.len();
    let mut outcome = PsoOutcome::default();
    if n < 2 {
        return outcome;
    }
    let s = scratch;
    s.velocity.clear();
    s.velocity.resize(n, Vector3::zeros());
    s.pbest.clear();
    s.pbest.extend_from_slice(poses);
    s.pbest_lw.clear();
    for i in 0..n {
        log_weights[i] = prior_log_weights[i] + log_likelihood(i, &poses[i]);
    }
    s.pbest_lw.extend_from_slice(log_weights);
    s.movers.clear();
    s.movers.extend(0..n);
    let bound = params.neff_bound * n as f64;
    for k in 0..params.max_iterations {
        normalise_log_weights(log_weights, &mut s.weights);
        if effective_sample_size(&s.weights) >= bound {
            break;
        }
        outcome.iterations += 1;
        let alpha = params.alpha(k);
        let omega = params.omega(alpha);
        // Eqs. (8)–(9) for the movers, Eq. (10) for their weights.
        let g = (0..n)
            .max_by(|&a, &b| log_weights[a].total_cmp(&log_weights[b]))
            .unwrap_or(0);
        let gbest = poses[g];
        for &i in &s.movers {
            let to_p = pose_diff(&s.pbest[i], &poses[i]);
            let to_g = pose_diff(&gbest, &poses[i]);
            let mut v = s.velocity[i];
            for d in 0..3 {
                let (r1, r2) = (rng.unit(), rng.unit());
                v[d] = omega * (v[d] + params.c1 * r1 * to_p[d] + params.c2 * r2 * to_g[d]);
            }
            s.velocity[i] = v;
            let mut p = poses[i] + v;
            p[2] = wrap_angle(p[2]);
            poses[i] = p;
            log_weights[i] = prior_log_weights[i] + log_likelihood(i, &p);
            if log_weights[i] > s.pbest_lw[i] {
                s.pbest[i] = p;
                s.pbest_lw[i] = log_weights[i];
            }
        }
        // Eq. (11) and §4.1.2: split around the mean weight (1/N for normalised weights).
        let log_norm = normalise_log_weights(log_weights, &mut s.weights);
        let mean = 1.0 / n as f64;
        s.above.clear();
        s.above.extend((0..n).filter(|&i| s.weights[i] >= mean));
        s.next_movers.clear();
        s.next_movers
            .extend((0..n).filter(|&i| s.weights[i] < mean));
        if s.above.is_empty() || s.next_movers.is_empty() {
            break;
        }
        // Eqs. (12)–(19): each inferior particle is replaced by a new one.
        for &m in &s.next_movers {
            let l = s.above[rng.below(s.above.len() as u64) as usize];
            let (pose, w) = crossover_mutation(
                &poses[l],
                s.weights[l],
                &poses[m],
                s.weights[m],
                mean,
                alpha,
            );
            poses[m] = pose;
            log_weights[m] = libm::log(w) + log_norm;
            s.pbest[m] = pose;
            s.pbest_lw[m] = log_weights[m];
            outcome.replacements += 1;
        }
        core::mem::swap(&mut s.movers, &mut s.next_movers);
    }
    outcome
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constriction_with_the_papers_constants_is_alpha() {
        let p = PsoParams::default();
        assert!((p.omega(0.5) - 0.5).abs() < 1e-12);
        // φ = 4.1 (Clerc's classic): ω = 2α / |2 − 4.1 − √(0.41)| ≈ 0.7298 for α = 1.
        let q = PsoParams {
            c1: 2.05,
            c2: 2.05,
            ..p
        };
        assert!((q.omega(1.0) - 0.729_843_8).abs() < 1e-6);
        assert!((p.alpha(0) - 0.6).abs() < 1e-12);
        assert!((p.alpha(p.max_iterations - 1) - 0.4).abs() < 1e-12);
        assert!(p.alpha(1) < p.alpha(0) && p.alpha(1) > p.alpha(2));
    }

    #[test]
    fn new_particle_lies_between_its_parents_and_so_does_its_weight() {
        let s_l = Vector3::new(10.0, 5.0, 3.0);
        let s_m = Vector3::new(12.0, 4.0, -3.0);
        for (w_l, w_m) in [(0.1, 0.01), (0.2, 0.0), (0.11, 0.09), (0.5, 0.05)] {
            let (s, w) = crossover_mutation(&s_l, w_l, &s_m, w_m, 0.1, 0.5);
            assert!(w_m <= w && w <= w_l, "{w_m} {w} {w_l}");
            // On the segment, the heading along the short arc across ±π.
            let d = pose_diff(&s, &s_m);
            let full = pose_diff(&s_l, &s_m);
            let lambda = d[0] / full[0];
            assert!((0.0..=1.0).contains(&lambda));
            assert!((d - full * lambda).norm() < 1e-12, "{d} {full}");
        }
        // At w_l = w̄ the new particle is the crossover point α S_l + (1 − α) S_m.
        let (s, _) = crossover_mutation(&s_l, 0.1, &s_m, 0.0, 0.1, 0.4);
        assert!((s[0] - (0.4 * 10.0 + 0.6 * 12.0)).abs() < 1e-12);
        // Far better than the mean: the new particle is S_l.
        let (s, w) = crossover_mutation(&s_l, 0.5, &s_m, 0.0, 0.1, 0.5);
        assert!((s - s_l).norm() < 1e-12 && w == 0.5);
    }

    #[test]
    fn the_loop_raises_neff_on_a_degenerate_set_and_leaves_a_healthy_one() {
        // A 1-D likelihood peaked at x = 0 over poses spread along x.
        let like = |_: usize, p: &Vector3<f64>| -0.5 * p[0] * p[0] / 0.01;
        let n = 20;
        let mut rng = SeededRng::new(9);
        let mut poses: Vec<Vector3<f64>> = (0..n)
            .map(|i| Vector3::new(i as f64 * 0.2 - 2.0, 0.0, 0.0))
            .collect();
        let prior = alloc::vec![0.0; n];
        let mut lw = alloc::vec![0.0; n];
        let mut scratch = PsoScratch::default();
        let params = PsoParams {
            max_iterations: 50,
            ..PsoParams::default()
        };
        let out = pso_ga_sampling(
            &mut poses,
            &mut lw,
            &prior,
            like,
            &params,
            &mut rng,
            &mut scratch,
        );
        assert!(out.iterations >= 1 && out.replacements >= 1, "{out:?}");
        let mut w = Vec::new();
        normalise_log_weights(&lw, &mut w);
        assert!(effective_sample_size(&w) >= 0.5 * n as f64, "{out:?}");
        // Particles moved towards the peak.
        let spread: f64 = poses.iter().map(|p| p[0].abs()).sum::<f64>() / n as f64;
        assert!(spread < 0.5, "{spread}");

        // A set that is already healthy is not touched.
        let flat = |_: usize, _: &Vector3<f64>| 0.0;
        let before = poses.clone();
        let out = pso_ga_sampling(
            &mut poses,
            &mut lw,
            &prior,
            flat,
            &params,
            &mut rng,
            &mut scratch,
        );
        assert_eq!(out, PsoOutcome::default());
        assert_eq!(poses, before);
    }
}
