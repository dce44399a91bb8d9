//! Simulated annealing over a bounded parameter vector (paper 002 §V-A; Kirkpatrick et al. 1983).
//!
//! The search keeps a current solution `v̂` with cost `J(v̂)`. At epoch `i` (from 0):
//!
//! 1. the temperature is `Υ_i = Υ_0 · η^i` (geometric cooling; defaults `Υ_0 = 1.0`,
//!    `η = 0.955`, §VI-A);
//! 2. each of `K` candidates (default 1, the paper's scheme) is `v = v̂ + Δv` with
//!    `Δv_k ~ N(0, σ · Υ_i)` **in units of the parameter's range** — `Δv_k = z · σ · Υ_i ·
//!    (hi_k − lo_k)`, `z` standard normal (default `σ = 0.35`) — clamped to `[lo_k, hi_k]`,
//!    integer parameters rounded to the nearest integer after clamping;
//! 3. the candidates' costs are computed (by a [`BatchCost`]: possibly in parallel, always
//!    returned in candidate order), and the cheapest one (the first among equals) is kept;
//! 4. it is accepted if `J(v) ≤ J(v̂)`, otherwise with the Boltzmann probability
//!    `p = exp(−(J(v) − J(v̂)) / Υ_i)`.
//!
//! Optionally (not the paper's; [`AnnealParams::restart`], default off) the walk returns to the
//! best solution so far every `R` epochs when it has drifted to a costlier one.
//!
//! The paper writes `ΔJ = J(v̂) − J(v)` and `p = e^{−ΔJ/T_i}`, which would give `p > 1` for
//! every worse candidate; its text ("for small values of `T_i`, `p` tends to 0 … accepting only
//! the candidate solutions that improve `J(v̂)`") fixes the sign used here: `ΔJ` is the
//! *increase* of the cost. The paper uses one symbol family for the temperature that scales
//! the perturbation (`Υ_i`) and the one in the acceptance (`T_i = T_0 η^i`); both are the same
//! `Υ_i` here.
//!
//! The start is random within the bounds (§VI-A: "an initial parameter set, which values were
//! randomly selected within their bounds") unless one is given. The best solution ever
//! evaluated is returned with the history of every epoch (`J(v)`, `J(v̂)` and the best, the
//! curves of the paper's Figs. 8 and 9).
//!
//! # Determinism
//!
//! All random numbers come from one [`SeededRng`] drawn in a fixed order on the calling thread
//! (`K · n` normals, then one uniform, per epoch, whatever the outcome); costs influence only
//! which candidate is kept and whether it is accepted. So a [`BatchCost`] that returns each
//! candidate's cost as a pure function of the candidate — however many threads compute it —
//! gives bit-identical results for a fixed seed. A cost that is not finite (NaN, ±∞) counts as
//! `+∞`: never kept over a finite one, never accepted over a finite current cost.
//!
//! `no_std` (`alloc` + `libm`).

use alloc::string::String;
use alloc::vec::Vec;
use core::fmt;

use crate::rng::SeededRng;

/// One tunable parameter: a name, closed bounds, continuous or integer.
#[derive(Clone, Debug, PartialEq)]
pub struct Param {
    /// Name (for reports and error messages).
    pub name: String,
    /// Lower bound (inclusive).
    pub lo: f64,
    /// Upper bound (inclusive).
    pub hi: f64,
    /// Integer-valued (candidates are rounded to the nearest integer).
    pub integer: bool,
}

impl Param {
    /// A continuous parameter in `[lo, hi]`.
    pub fn real(name: &str, lo: f64, hi: f64) -> Self {
        Param {
            name: String::from(name),
            lo,
            hi,
            integer: false,
        }
    }

    /// An integer parameter in `[lo, hi]` (bounds are integers).
    pub fn integer(name: &str, lo: i64, hi: i64) -> Self {
        Param {
            name: String::from(name),
            lo: lo as f64,
            hi: hi as f64,
            integer: true,
        }
    }

    /// The width of the range, `hi − lo`.
    pub fn range(&self) -> f64 {
        self.hi - self.lo
    }

    /// `v` clamped to the bounds and, for an integer parameter, rounded to the nearest integer.
    pub fn project(&self, v: f64) -> f64 {
        let v = if v.is_nan() { self.lo } else { v };
        let v = v.clamp(self.lo, self.hi);
        if self.integer {
            libm::round(v).clamp(self.lo, self.hi)
        } else {
            v
        }
    }

    fn check(&self, index: usize) -> Result<(), AnnealError> {
        let bad = |what: &'static str| AnnealError::Param { index, what };
        if !(self.lo.is_finite() && self.hi.is_finite()) {
            return Err(bad("bounds must be finite"));
        }
        if self.lo > self.hi {
            return Err(bad("lower bound above upper bound"));
        }
        if self.integer && (libm::round(self.lo) != self.lo || libm::round(self.hi) != self.hi) {
            return Err(bad("integer parameter with non-integer bounds"));
        }
        Ok(())
    }
}

/// Settings of the annealing (defaults: the paper's §VI-A values).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AnnealParams {
    /// Epochs (iterations). Default 150.
    pub epochs: usize,
    /// Initial temperature `Υ_0`. Default 1.0. Must be ≥ 0 and finite.
    pub upsilon0: f64,
    /// Cooling factor `η` (`Υ_i = Υ_0 η^i`). Default 0.955. Must be in (0, 1].
    pub eta: f64,
    /// Perturbation standard deviation `σ`, in units of each parameter's range. Default 0.35.
    /// Must be ≥ 0 and finite.
    pub sigma: f64,
    /// Candidates drawn per epoch around `v̂` (the cheapest goes to the acceptance test).
    /// Default 1 (the paper's scheme). Must be ≥ 1.
    pub candidates: usize,
    /// Restart period `R`: at the start of every epoch `i > 0` that is a multiple of `R`, the
    /// walk returns to the best solution evaluated so far (`v̂ ← v*`) if that is strictly
    /// cheaper than `J(v̂)`. Default 0: never (the paper's scheme). Draws no random number, so
    /// the determinism of the [module docs](self) holds for every `R`.
    pub restart: usize,
    /// Seed of the random start, the perturbations and the acceptance draws.
    pub seed: u64,
}

impl Default for AnnealParams {
    fn default() -> Self {
        AnnealParams {
            epochs: 150,
            upsilon0: 1.0,
            eta: 0.955,
            sigma: 0.35,
            candidates: 1,
            restart: 0,
            seed: 1,
        }
    }
}

impl AnnealParams {
    /// The temperature `Υ_i = Υ_0 · η^i` of epoch `i`.
    pub fn temperature(&self, epoch: usize) -> f64 {
        self.upsilon0 * libm::pow(self.eta, epoch as f64)
    }

    fn check(&self) -> Result<(), AnnealError> {
        let bad = |what: &'static str| Err(AnnealError::Settings(what));
        if !(self.upsilon0 >= 0.0 && self.upsilon0.is_finite()) {
            return bad("upsilon0 must be finite and >= 0");
        }
        if !(self.eta > 0.0 && self.eta <= 1.0) {
            return bad("eta must be in (0, 1]");
        }
        if !(self.sigma >= 0.0 && self.sigma.is_finite()) {
            return bad("sigma must be finite and >= 0");
        }
        if self.candidates == 0 {
            return bad("candidates must be >= 1");
        }
        Ok(())
    }
}

/// Why an annealing run cannot start.
#[derive(Clone, Debug, PartialEq)]
pub enum AnnealError {
    /// No parameters.
    Empty,
    /// Parameter `index` is malformed.
    Param {
        /// Index in the space.
        index: usize,
        /// What is wrong.
        what: &'static str,
    },
    /// A setting is out of range.
    Settings(&'static str),
    /// The start vector has the wrong length or a value outside the bounds.
    Start {
        /// Index of the offending value (the length if the length is wrong).
        index: usize,
    },
    /// The cost function returned the wrong number of costs.
    CostCount {
        /// Costs expected.
        expected: usize,
        /// Costs returned.
        got: usize,
    },
}

impl fmt::Display for AnnealError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            AnnealError::Empty => f.write_str("no parameters to tune"),
            AnnealError::Param { index, what } => write!(f, "parameter {index}: {what}"),
            AnnealError::Settings(what) => f.write_str(what),
            AnnealError::Start { index } => {
                write!(f, "start vector: value {index} missing or out of bounds")
            }
            AnnealError::CostCount { expected, got } => {
                write!(
                    f,
                    "cost function returned {got} costs for {expected} candidates"
                )
            }
        }
    }
}

impl core::error::Error for AnnealError {}

/// Costs of a batch of candidates, in order. Implementations may compute them in parallel; for
/// results independent of the thread count each cost must be a function of its candidate only.
pub trait BatchCost {
    /// Writes the cost of `candidates[k]` to `out[k]` (`out.len() == candidates.len()`).
    fn costs(&mut self, candidates: &[Vec<f64>], out: &mut [f64]);
}

/// A [`BatchCost`] from a closure over one candidate, evaluated in turn on the calling thread.
#[derive(Clone, Copy, Debug)]
pub struct Sequential<F>(pub F);

impl<F: FnMut(&[f64]) -> f64> BatchCost for Sequential<F> {
    fn costs(&mut self, candidates: &[Vec<f64>], out: &mut [f64]) {
        for (c, o) in candidates.iter().zip(out.iter_mut()) {
            *o = (self.0)(c);
        }
    }
}

/// One epoch of the search.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Epoch {
    /// Temperature `Υ_i`.
    pub temperature: f64,
    /// `J(v)`: cost of the candidate that went to the acceptance test.
    pub candidate: f64,
    /// `J(v̂)`: cost of the current solution after the test.
    pub current: f64,
    /// Lowest cost evaluated so far (start included).
    pub best: f64,
    /// The candidate was accepted.
    pub accepted: bool,
}

/// What a run found.
#[derive(Clone, Debug, PartialEq)]
pub struct AnnealResult {
    /// The start (given or drawn).
    pub start: Vec<f64>,
    /// Its cost.
    pub start_cost: f64,
    /// The lowest-cost solution evaluated (the earliest among equals).
    pub best: Vec<f64>,
    /// Its cost.
    pub best_cost: f64,
    /// The current solution at the end.
    pub current: Vec<f64>,
    /// One entry per epoch.
    pub history: Vec<Epoch>,
    /// Cost evaluations, the start included.
    pub evaluations: usize,
}

fn sanitize(c: f64) -> f64 {
    if c.is_finite() { c } else { f64::INFINITY }
}

/// Checks `space`, `settings` and `start` as [`anneal_with`] does, without running anything.
pub fn check(
    space: &[Param],
    settings: &AnnealParams,
    start: Option<&[f64]>,
) -> Result<(), AnnealError> {
    if space.is_empty() {
        return Err(AnnealError::Empty);
    }
    for (i, p) in space.iter().enumerate() {
        p.check(i)?;
    }
    settings.check()?;
    if let Some(s) = start {
        if s.len() != space.len() {
            return Err(AnnealError::Start { index: s.len() });
        }
        for (i, (v, p)) in s.iter().zip(space).enumerate() {
            if !(v.is_finite() && *v >= p.lo && *v <= p.hi) {
                return Err(AnnealError::Start { index: i });
            }
        }
    }
    Ok(())
}

/// Simulated annealing of `cost` over `space`: see the [module docs](self). `start` (projected
/// onto the space: clamped, integers rounded) replaces the random start if given.
pub fn anneal_with<C: BatchCost + ?Sized>(
    space: &[Param],
    settings: &AnnealParams,
    start: Option<&[f64]>,
    cost: &mut C,
) -> Result<AnnealResult, AnnealError> {
    anneal_observed(space, settings, start, cost, |_, _| {})
}

/// [`anneal_with`] calling `observe(i, &epoch)` after every epoch (progress reports).
pub fn anneal_observed<C: BatchCost + ?Sized>(
    space: &[Param],
    settings: &AnnealParams,
    start: Option<&[f64]>,
    cost: &mut C,
    mut observe: impl FnMut(usize, &Epoch),
) -> Result<AnnealResult, AnnealError> {
    check(space, settings, start)?;
    let mut rng = SeededRng::new(settings.seed);
    let start: Vec<f64> = match start {
        Some(s) => s.iter().zip(space).map(|(v, p)| p.project(*v)).collect(),
        None => space
            .iter()
            .map(|p| p.project(p.lo + rng.unit() * p.range()))
            .collect(),
    };
    let mut batch: Vec<Vec<f64>> = alloc::vec![start.clone()];
    let mut costs = alloc::vec![0.0f64; 1];
    eval(cost, &batch, &mut costs)?;
    let start_cost = sanitize(costs[0]);
    let mut evaluations = 1;
    let mut current = start.clone();
    let mut current_cost = start_cost;
    let mut best = start.clone();
    let mut best_cost = start_cost;
    let k = settings.candidates;
    batch.resize(k, Vec::new());
    costs.resize(k, 0.0);
    let mut history = Vec::with_capacity(settings.epochs);
    for i in 0..settings.epochs {
        if settings.restart > 0 && i > 0 && i % settings.restart == 0 && best_cost < current_cost {
            current.clone_from(&best);
            current_cost = best_cost;
        }
        let temperature = settings.temperature(i);
        let scale = settings.sigma * temperature;
        for cand in batch.iter_mut() {
            cand.clear();
            for (v, p) in current.iter().zip(space) {
                cand.push(p.project(v + rng.normal() * scale * p.range()));
            }
        }
        let u = rng.unit();
        eval(cost, &batch, &mut costs)?;
        evaluations += k;
        let mut pick = 0;
        for j in 1..k {
            if sanitize(costs[j]) < sanitize(costs[pick]) {
                pick = j;
            }
        }
        let c = sanitize(costs[pick]);
        let accepted = c <= current_cost
            || (c.is_finite()
                && temperature > 0.0
                && u < libm::exp(-(c - current_cost) / temperature));
        if c < best_cost {
            best_cost = c;
            best.clone_from(&batch[pick]);
        }
        if accepted {
            current.clone_from(&batch[pick]);
            current_cost = c;
        }
        let epoch = Epoch {
            temperature,
            candidate: c,
            current: current_cost,
            best: best_cost,
            accepted,
        };
        observe(i, &epoch);
        history.push(epoch);
    }
    Ok(AnnealResult {
        start,
        start_cost,
        best,
        best_cost,
        current,
        history,
        evaluations,
    })
}

fn eval<C: BatchCost + ?Sized>(
    cost: &mut C,
    batch: &[Vec<f64>],
    out: &mut [f64],
) -> Result<(), AnnealError> {
    if out.len() != batch.len() {
        return Err(AnnealError::CostCount {
            expected: batch.len(),
            got: out.len(),
        });
    }
    cost.costs(batch, out);
    Ok(())
}

/// Simulated annealing of a cost over one candidate at a time, on the calling thread.
pub fn anneal(
    space: &[Param],
    settings: &AnnealParams,
    start: Option<&[f64]>,
    cost: impl FnMut(&[f64]) -> f64,
) -> Result<AnnealResult, AnnealError> {
    anneal_with(space, settings, start, &mut Sequential(cost))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn projection_clamps_and_rounds() {
        let p = Param::integer("n", 5, 40);
        assert_eq!(p.project(4.2), 5.0);
        assert_eq!(p.project(17.5), 18.0);
        assert_eq!(p.project(99.0), 40.0);
        assert_eq!(p.project(f64::NAN), 5.0);
        let q = Param::real("w", 0.0, 1.0);
        assert_eq!(q.project(0.25), 0.25);
        assert_eq!(q.project(-3.0), 0.0);
    }

    #[test]
    fn temperature_is_geometric() {
        let s = AnnealParams::default();
        assert_eq!(s.temperature(0), 1.0);
        assert!((s.temperature(2) - 0.955 * 0.955).abs() < 1e-15);
    }
}
