//! Judging a denoiser against labelled noise: signal ratio, noise ratio, SNR, and the ROC curve
//! over a parameter sweep with its area.
//!
//! The definitions follow paper 004 (FEMF-8N, eq. 6 in the numbering of
//! [`femf8n`](crate::filter::femf8n)), read the way its tables require: the raw stream there has
//! a *negative* SNR, which is only possible if the SNR compares signal with noise (not all
//! events with noise), so
//!
//! - **SR** (signal ratio) = signal events kept / signal events in — the true-positive rate;
//! - **NR** (noise ratio) = noise events kept / noise events in — the false-positive rate;
//! - **SNR** = 10 · log₁₀(signal events out / noise events out), in dB; for the input stream the
//!   same ratio over the input.
//!
//! (The paper prints `SR = E_o / E_i` and `SNR = 10 log₁₀(E_o / E_noise,o)` with `E_o`, `E_i`
//! the output and input *counts*; taken literally SR would be the fraction of all events kept
//! and the raw SNR could not be negative. Its tables are not consistent with either reading to
//! the last digit, so the reading that makes the metrics mean what the text says they mean is
//! used here.)
//!
//! The **ROC** curve plots SR against NR, one point per parameter value of a sweep; its area
//! ([`auc`]) is computed by the trapezoidal rule over the points sorted by NR, closed with the
//! corners (0, 0) — a filter that keeps nothing — and (1, 1) — one that keeps everything. An
//! AUC of 0.5 is chance; 1 is a perfect separation. A sweep that stays far from the corners
//! is closed by straight lines, so compare AUCs over the same sweep range.
//!
//! Pure functions over counts and sequences, `no_std`.

use alloc::vec::Vec;
use core::fmt;

use crate::event::Event;

/// Signal and noise counts before and after a denoiser.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DenoiseCounts {
    /// Signal events in the input.
    pub signal_in: u64,
    /// Noise events in the input.
    pub noise_in: u64,
    /// Signal events in the output.
    pub signal_out: u64,
    /// Noise events in the output.
    pub noise_out: u64,
}

impl DenoiseCounts {
    /// SR: signal kept / signal in (`NaN` without signal).
    pub fn signal_ratio(&self) -> f64 {
        self.signal_out as f64 / self.signal_in as f64
    }

    /// NR: noise kept / noise in (`NaN` without noise).
    pub fn noise_ratio(&self) -> f64 {
        self.noise_out as f64 / self.noise_in as f64
    }

    /// SNR of the output, dB: `10 · log₁₀(signal out / noise out)`; `+∞` if no noise is left,
    /// `−∞` if no signal is.
    pub fn snr_db(&self) -> f64 {
        snr_db(self.signal_out, self.noise_out)
    }

    /// SNR of the input, dB.
    pub fn input_snr_db(&self) -> f64 {
        snr_db(self.signal_in, self.noise_in)
    }

    /// This result as a point of an ROC curve, tagged with the swept parameter's value.
    pub fn roc_point(&self, param: f64) -> RocPoint {
        RocPoint {
            param,
            noise_ratio: self.noise_ratio(),
            signal_ratio: self.signal_ratio(),
        }
    }
}

/// `10 · log₁₀(signal / noise)` in dB.
pub fn snr_db(signal: u64, noise: u64) -> f64 {
    10.0 * libm::log10(signal as f64 / noise as f64)
}

/// The output of a filter is not a subsequence of its input, so it cannot be scored.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct NotASubsequence {
    /// Index in the output of the first event not found in the rest of the input.
    pub output_index: usize,
}

impl fmt::Display for NotASubsequence {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "output event {} is not in the input after the events matched before it",
            self.output_index
        )
    }
}

impl core::error::Error for NotASubsequence {}

/// Counts signal and noise in a filter's `input` (events with `true` for noise) and in its
/// `output`, which must be a subsequence of the input (every filter's output is). Output events
/// are matched to the earliest possible input events in order; two identical events with
/// different labels are indistinguishable to any filter, and are attributed in input order.
pub fn score(
    input: impl IntoIterator<Item = (Event, bool)>,
    output: &[Event],
) -> Result<DenoiseCounts, NotASubsequence> {
    let mut counts = DenoiseCounts::default();
    let mut next = 0usize;
    for (event, noise) in input {
        let kept = output.get(next) == Some(&event);
        if kept {
            next += 1;
        }
        match (noise, kept) {
            (false, k) => {
                counts.signal_in += 1;
                counts.signal_out += u64::from(k);
            }
            (true, k) => {
                counts.noise_in += 1;
                counts.noise_out += u64::from(k);
            }
        }
    }
    if next < output.len() {
        return Err(NotASubsequence { output_index: next });
    }
    Ok(counts)
}

/// One point of an ROC curve.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RocPoint {
    /// The swept parameter's value at this point.
    pub param: f64,
    /// NR, the false-positive rate (x axis).
    pub noise_ratio: f64,
    /// SR, the true-positive rate (y axis).
    pub signal_ratio: f64,
}

/// Area under the ROC curve through `points` (see the [module docs](self)): trapezoids over the
/// points sorted by NR (then SR), closed by (0, 0) and (1, 1). Points with a `NaN` ratio are
/// ignored; no points give 0.5 (the diagonal).
pub fn auc(points: &[RocPoint]) -> f64 {
    let mut xy: Vec<(f64, f64)> = points
        .iter()
        .filter(|p| !p.noise_ratio.is_nan() && !p.signal_ratio.is_nan())
        .map(|p| (p.noise_ratio, p.signal_ratio))
        .collect();
    xy.push((0.0, 0.0));
    xy.push((1.0, 1.0));
    xy.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    xy.windows(2)
        .map(|w| (w[1].0 - w[0].0) * (w[0].1 + w[1].1) / 2.0)
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::event::Timestamp;

    fn ev(t: i64) -> Event {
        Event::new(Timestamp(t), 1, 1, true)
    }

    #[test]
    fn scores_a_subsequence_and_rejects_anything_else() {
        let input = [
            (ev(1), false),
            (ev(2), true),
            (ev(3), false),
            (ev(4), true),
            (ev(5), true),
        ];
        let c = score(input, &[ev(1), ev(4)]).unwrap();
        assert_eq!(
            c,
            DenoiseCounts {
                signal_in: 2,
                noise_in: 3,
                signal_out: 1,
                noise_out: 1
            }
        );
        assert_eq!(c.signal_ratio(), 0.5);
        assert!((c.noise_ratio() - 1.0 / 3.0).abs() < 1e-12);
        assert_eq!(c.snr_db(), 0.0);
        assert!((c.input_snr_db() - 10.0 * (2.0f64 / 3.0).log10()).abs() < 1e-12);
        assert_eq!(
            score(input, &[ev(4), ev(1)]),
            Err(NotASubsequence { output_index: 1 })
        );
        assert_eq!(
            score(input, &[ev(9)]),
            Err(NotASubsequence { output_index: 0 })
        );
        let none = score(input, &[]).unwrap();
        assert!(none.snr_db().is_nan()); // 0 / 0
        let clean = score(input, &[ev(1)]).unwrap();
        assert_eq!(clean.snr_db(), f64::INFINITY);
    }

    #[test]
    fn auc_of_known_curves() {
        let p = |nr: f64, sr: f64| RocPoint {
            param: 0.0,
            noise_ratio: nr,
            signal_ratio: sr,
        };
        assert_eq!(auc(&[]), 0.5);
        assert_eq!(auc(&[p(0.0, 1.0)]), 1.0);
        assert_eq!(auc(&[p(0.5, 0.5)]), 0.5);
        // (0,0) (0.2,0.8) (1,1): 0.2·0.4 + 0.8·0.9 = 0.8.
        assert!((auc(&[p(0.2, 0.8)]) - 0.8).abs() < 1e-12);
        // Order of the points does not matter; NaN points are ignored.
        let a = auc(&[p(0.6, 0.9), p(0.1, 0.5), p(f64::NAN, 0.3)]);
        let b = auc(&[p(0.1, 0.5), p(0.6, 0.9)]);
        assert_eq!(a, b);
        assert!((b - (0.1 * 0.25 + 0.5 * 0.7 + 0.4 * 0.95)).abs() < 1e-12);
    }
}
