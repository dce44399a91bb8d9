//! Intrusion detection against ground truth (paper 002 §V-B, Eqs. 2–6): the per-window report
//! type both the IM pipeline and the simulator's labels use, its text form, and the confusion
//! counts with Accuracy, Precision, TPR and FPR.
//!
//! # Text form (used by scripts outside the project: keep it)
//!
//! One line per reported intruder per report time, `t[s] track_id cx cy w h` (centroid and
//! bounding box in pixels), and `t none` for a report time with no intruder. `t` has six
//! decimals (exact microseconds); the others one.
//!
//! # Counting (§V-B)
//!
//! At each report time present in either list: no intruder in both → one **TN**. Otherwise
//! reported intruders are matched to ground-truth ones greedily by increasing centroid distance,
//! a pair counting only if the distance is below the threshold: each match is a **TP**; each
//! unmatched ground truth is a **FN** (the paper: "the object detector reports an intrusion and
//! IM does not, or the distance between the centroids … is greater than the threshold"); each
//! unmatched report beyond the unmatched ground truths is a **FP** (an intrusion nobody is at) —
//! so a single report far from a single intruder is one FN, as in the paper, not also a FP.

use alloc::string::String;
use alloc::vec::Vec;
use core::fmt;

use crate::event::Timestamp;

/// One reported (or labelled) intruder: a track, its centroid and bounding box.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Intruder {
    /// Identity of the track (for labels: the simulated intruder's index).
    pub track_id: u32,
    /// Centroid, pixels.
    pub cx: f64,
    /// Centroid, pixels.
    pub cy: f64,
    /// Bounding-box width, pixels.
    pub w: f64,
    /// Bounding-box height, pixels.
    pub h: f64,
}

/// One line of a report: at time `t`, one intruder, or none at all.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Detection {
    /// The report time.
    pub t: Timestamp,
    /// The intruder, or `None` for "no intruder at `t`".
    pub intruder: Option<Intruder>,
}

impl crate::event::Timed for Detection {
    fn time(&self) -> Timestamp {
        self.t
    }
}

impl fmt::Display for Detection {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.intruder {
            None => write!(f, "{} none", self.t),
            Some(i) => write!(
                f,
                "{} {} {:.1} {:.1} {:.1} {:.1}",
                self.t, i.track_id, i.cx, i.cy, i.w, i.h
            ),
        }
    }
}

/// Why a detections text does not parse: the 1-based line and what was wrong.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ParseDetectionError {
    /// 1-based line number.
    pub line: usize,
    /// What was wrong.
    pub message: String,
}

impl fmt::Display for ParseDetectionError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "line {}: {}", self.line, self.message)
    }
}

impl core::error::Error for ParseDetectionError {}

/// Parses the text form (blank lines and `#` comments skipped).
pub fn parse_detections(text: &str) -> Result<Vec<Detection>, ParseDetectionError> {
    let mut out = Vec::new();
    for (k, line) in text.lines().enumerate() {
        let err = |m: &str| ParseDetectionError {
            line: k + 1,
            message: String::from(m),
        };
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let mut parts = line.split_ascii_whitespace();
        let t = parts
            .next()
            .and_then(|s| Timestamp::parse_seconds(s).ok())
            .ok_or_else(|| err("expected a time in seconds"))?;
        let rest: Vec<&str> = parts.collect();
        let intruder = match rest.as_slice() {
            ["none"] => None,
            [id, cx, cy, w, h] => {
                let num = |s: &str| {
                    s.parse::<f64>()
                        .ok()
                        .filter(|v| v.is_finite())
                        .ok_or_else(|| err("expected a finite number"))
                };
                Some(Intruder {
                    track_id: id.parse().map_err(|_| err("expected a track id"))?,
                    cx: num(cx)?,
                    cy: num(cy)?,
                    w: num(w)?,
                    h: num(h)?,
                })
            }
            _ => return Err(err("expected `t none` or `t track_id cx cy w h`")),
        };
        out.push(Detection { t, intruder });
    }
    Ok(out)
}

/// True/false positives and negatives (§V-B).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Confusion {
    /// True positives.
    pub tp: u64,
    /// False positives.
    pub fp: u64,
    /// True negatives.
    pub tn: u64,
    /// False negatives.
    pub fn_: u64,
}

fn ratio(a: u64, b: u64) -> Option<f64> {
    (b > 0).then(|| a as f64 / b as f64)
}

impl Confusion {
    /// Eqs. (2)/(3): `(TP + TN) / (P + N)`; `None` with nothing counted.
    pub fn accuracy(&self) -> Option<f64> {
        ratio(self.tp + self.tn, self.tp + self.tn + self.fp + self.fn_)
    }

    /// Eq. (4): `TP / (TP + FP)`.
    pub fn precision(&self) -> Option<f64> {
        ratio(self.tp, self.tp + self.fp)
    }

    /// Eq. (5): `TP / (TP + FN)`.
    pub fn tpr(&self) -> Option<f64> {
        ratio(self.tp, self.tp + self.fn_)
    }

    /// Eq. (6): `FP / (FP + TN)`.
    pub fn fpr(&self) -> Option<f64> {
        ratio(self.fp, self.fp + self.tn)
    }
}

impl core::ops::AddAssign for Confusion {
    fn add_assign(&mut self, o: Confusion) {
        self.tp += o.tp;
        self.fp += o.fp;
        self.tn += o.tn;
        self.fn_ += o.fn_;
    }
}

/// The intruders of `list` at each report time, sorted by time.
fn by_time(list: &[Detection]) -> Vec<(Timestamp, Vec<Intruder>)> {
    let mut sorted: Vec<&Detection> = list.iter().collect();
    sorted.sort_by_key(|d| d.t);
    let mut out: Vec<(Timestamp, Vec<Intruder>)> = Vec::new();
    for d in sorted {
        if out.last().is_none_or(|(t, _)| *t != d.t) {
            out.push((d.t, Vec::new()));
        }
        if let (Some(i), Some(last)) = (d.intruder, out.last_mut()) {
            last.1.push(i);
        }
    }
    out
}

/// Counts one report time: see the [module docs](self).
pub fn compare_window(truth: &[Intruder], reported: &[Intruder], max_distance: f64) -> Confusion {
    if truth.is_empty() && reported.is_empty() {
        return Confusion {
            tn: 1,
            ..Confusion::default()
        };
    }
    let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
    for (i, g) in truth.iter().enumerate() {
        for (j, d) in reported.iter().enumerate() {
            let dist = libm::hypot(g.cx - d.cx, g.cy - d.cy);
            if dist < max_distance {
                pairs.push((dist, i, j));
            }
        }
    }
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    let mut used_g = alloc::vec![false; truth.len()];
    let mut used_d = alloc::vec![false; reported.len()];
    let mut tp = 0u64;
    for (_, i, j) in pairs {
        if !used_g[i] && !used_d[j] {
            used_g[i] = true;
            used_d[j] = true;
            tp += 1;
        }
    }
    let fn_ = truth.len() as u64 - tp;
    let extra = reported.len() as u64 - tp;
    Confusion {
        tp,
        fp: extra.saturating_sub(fn_),
        tn: 0,
        fn_,
    }
}

/// Compares reports with ground truth over every report time present in either.
pub fn evaluate(truth: &[Detection], reported: &[Detection], max_distance: f64) -> Confusion {
    let g = by_time(truth);
    let d = by_time(reported);
    let (mut i, mut j) = (0, 0);
    let mut c = Confusion::default();
    let empty: [Intruder; 0] = [];
    while i < g.len() || j < d.len() {
        let tg = g.get(i).map(|x| x.0);
        let td = d.get(j).map(|x| x.0);
        let t = match (tg, td) {
            (Some(a), Some(b)) => a.min(b),
            (Some(a), None) => a,
            (None, Some(b)) => b,
            (None, None) => break,
        };
        let gi: &[Intruder] = if tg == Some(t) { &g[i].1 } else { &empty };
        let dj: &[Intruder] = if td == Some(t) { &d[j].1 } else { &empty };
        c += compare_window(gi, dj, max_distance);
        i += usize::from(tg == Some(t));
        j += usize::from(td == Some(t));
    }
    c
}

#[cfg(test)]
mod tests {
    use super::*;
    use alloc::string::ToString;

    fn at(t: i64, cx: f64) -> Intruder {
        Intruder {
            track_id: t as u32,
            cx,
            cy: 10.0,
            w: 5.0,
            h: 8.0,
        }
    }

    #[test]
    fn text_round_trip_and_errors() {
        let d = [
            Detection {
                t: Timestamp(100_000),
                intruder: None,
            },
            Detection {
                t: Timestamp(200_000),
                intruder: Some(at(3, 12.5)),
            },
        ];
        let text: String = d.iter().map(|x| x.to_string() + "\n").collect();
        assert_eq!(text, "0.100000 none\n0.200000 3 12.5 10.0 5.0 8.0\n");
        assert_eq!(parse_detections(&text).unwrap(), d);
        let e = parse_detections("0.1 none\n0.2 1 2 3\n").unwrap_err();
        assert_eq!(e.line, 2);
        assert!(parse_detections("x none").is_err());
        assert!(parse_detections("0.1 1 NaN 1 1 1").is_err());
    }

    #[test]
    fn the_papers_four_outcomes() {
        let d = 20.0;
        assert_eq!(compare_window(&[], &[], d).tn, 1);
        assert_eq!(compare_window(&[], &[at(0, 5.0)], d).fp, 1);
        assert_eq!(compare_window(&[at(0, 5.0)], &[], d).fn_, 1);
        assert_eq!(compare_window(&[at(0, 5.0)], &[at(0, 15.0)], d).tp, 1);
        // Both report, centroids too far apart: a false negative (only).
        let far = compare_window(&[at(0, 5.0)], &[at(0, 95.0)], d);
        assert_eq!((far.fn_, far.fp, far.tp), (1, 0, 0));
        // One match and a spurious second report.
        let two = compare_window(&[at(0, 5.0)], &[at(0, 6.0), at(1, 90.0)], d);
        assert_eq!((two.tp, two.fp, two.fn_), (1, 1, 0));
    }

    #[test]
    fn evaluation_over_time_and_equations() {
        let t = |k: i64| Timestamp(k * 100_000);
        let truth = [
            Detection {
                t: t(1),
                intruder: None,
            },
            Detection {
                t: t(2),
                intruder: Some(at(0, 10.0)),
            },
            Detection {
                t: t(3),
                intruder: Some(at(0, 20.0)),
            },
            Detection {
                t: t(4),
                intruder: None,
            },
        ];
        let reported = [
            Detection {
                t: t(1),
                intruder: None,
            },
            Detection {
                t: t(2),
                intruder: Some(at(7, 12.0)),
            },
            Detection {
                t: t(3),
                intruder: None,
            },
            Detection {
                t: t(4),
                intruder: Some(at(7, 50.0)),
            },
        ];
        let c = evaluate(&truth, &reported, 20.0);
        assert_eq!(
            c,
            Confusion {
                tp: 1,
                fp: 1,
                tn: 1,
                fn_: 1
            }
        );
        assert_eq!(c.accuracy(), Some(0.5));
        assert_eq!(c.precision(), Some(0.5));
        assert_eq!(c.tpr(), Some(0.5));
        assert_eq!(c.fpr(), Some(0.5));
        assert_eq!(Confusion::default().accuracy(), None);
    }
}
