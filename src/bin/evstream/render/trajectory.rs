//! `evstream render trajectory --estimate FILE --groundtruth FILE --out PNG`: an estimated
//! trajectory (TUM format, as `run --pipeline vio --trajectory` writes it) against the ground
//! truth. Left: top view (x–y), ground truth black, estimate red. Right: x, y, z against time,
//! ground truth dark, estimate light (x red, y green, z blue). Grey grid lines every metre
//! (every second on the time axis).

use std::path::{Path, PathBuf};

use evstream::event::Pose;
use evstream::io::ecd::GroundTruthReader;
use evstream::metrics::trajectory3d as metrics;

use crate::CliError;

/// Options of `render trajectory`.
#[derive(Debug, clap::Args)]
pub(crate) struct TrajectoryArgs {
    /// Estimated trajectory, TUM format (`t x y z qx qy qz qw`).
    #[arg(long, value_name = "FILE")]
    estimate: PathBuf,
    /// Ground truth, same format (an ECD `groundtruth.txt`).
    #[arg(long, value_name = "FILE")]
    groundtruth: PathBuf,
    /// Output PNG.
    #[arg(long, value_name = "PNG")]
    out: PathBuf,
}

fn read(path: &Path) -> Result<Vec<Pose>, CliError> {
    let mut out = Vec::new();
    for p in GroundTruthReader::open(path).map_err(|e| CliError::input(path, e))? {
        out.extend(p.map_err(|e| CliError::data(format!("{}: {e}", path.display())))?);
    }
    if out.is_empty() {
        return Err(CliError::data(format!("{}: no poses", path.display())));
    }
    Ok(out)
}

struct Canvas {
    w: usize,
    h: usize,
    rgb: Vec<u8>,
}

impl Canvas {
    fn new(w: usize, h: usize) -> Self {
        Canvas {
            w,
            h,
            rgb: vec![255; w * h * 3],
        }
    }

    fn dot(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as usize) < self.w && (y as usize) < self.h {
            let k = (y as usize * self.w + x as usize) * 3;
            self.rgb[k..k + 3].copy_from_slice(&c);
        }
    }

    fn line(&mut self, a: (f64, f64), b: (f64, f64), c: [u8; 3]) {
        let n = ((b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as usize).clamp(1, 10_000);
        for i in 0..=n {
            let f = i as f64 / n as f64;
            let (x, y) = (a.0 + (b.0 - a.0) * f, a.1 + (b.1 - a.1) * f);
            self.dot(x.round() as i64, y.round() as i64, c);
            self.dot(x.round() as i64 + 1, y.round() as i64, c);
        }
    }
}

/// Maps data coordinates to a pixel box.
struct Frame {
    x0: f64,
    y0: f64,
    w: f64,
    h: f64,
    lo: (f64, f64),
    hi: (f64, f64),
}

impl Frame {
    fn map(&self, x: f64, y: f64) -> (f64, f64) {
        (
            self.x0 + (x - self.lo.0) / (self.hi.0 - self.lo.0).max(1e-9) * self.w,
            self.y0 + self.h - (y - self.lo.1) / (self.hi.1 - self.lo.1).max(1e-9) * self.h,
        )
    }

    fn grid(&self, c: &mut Canvas, step: (f64, f64)) {
        let grey = [215, 215, 215];
        let mut x = (self.lo.0 / step.0).ceil() * step.0;
        while x <= self.hi.0 {
            c.line(self.map(x, self.lo.1), self.map(x, self.hi.1), grey);
            x += step.0;
        }
        let mut y = (self.lo.1 / step.1).ceil() * step.1;
        while y <= self.hi.1 {
            c.line(self.map(self.lo.0, y), self.map(self.hi.0, y), grey);
            y += step.1;
        }
        let black = [0, 0, 0];
        let corners = [
            self.map(self.lo.0, self.lo.1),
            self.map(self.hi.0, self.lo.1),
            self.map(self.hi.0, self.hi.1),
            self.map(self.lo.0, self.hi.1),
        ];
        for i in 0..4 {
            c.line(corners[i], corners[(i + 1) % 4], black);
        }
    }

    fn polyline(&self, c: &mut Canvas, pts: impl Iterator<Item = (f64, f64)>, color: [u8; 3]) {
        let mut prev: Option<(f64, f64)> = None;
        for (x, y) in pts {
            let p = self.map(x, y);
            if let Some(q) = prev {
                c.line(q, p, color);
            }
            prev = Some(p);
        }
    }
}

fn bounds(points: impl Iterator<Item = (f64, f64)>) -> ((f64, f64), (f64, f64)) {
    let mut lo = (f64::INFINITY, f64::INFINITY);
    let mut hi = (f64::NEG_INFINITY, f64::NEG_INFINITY);
    for (x, y) in points {
        if x.is_finite() && y.is_finite() {
            lo = (lo.0.min(x), lo.1.min(y));
            hi = (hi.0.max(x), hi.1.max(y));
        }
    }
    let pad = |a: f64, b: f64| ((b - a) * 0.05).max(0.05);
    let (px, py) = (pad(lo.0, hi.0), pad(lo.1, hi.1));
    ((lo.0 - px, lo.1 - py), (hi.0 + px, hi.1 + py))
}

pub(crate) fn render(a: TrajectoryArgs) -> Result<(), CliError> {
    let est = read(&a.estimate)?;
    let gt = read(&a.groundtruth)?;
    let (w, h) = (1200usize, 600usize);
    let mut c = Canvas::new(w, h);
    // Top view, equal scale.
    let xy = |p: &Pose| (p.position.x, p.position.y);
    let (mut lo, mut hi) = bounds(gt.iter().map(xy).chain(est.iter().map(xy)));
    let span = (hi.0 - lo.0).max(hi.1 - lo.1);
    let mid = ((lo.0 + hi.0) / 2.0, (lo.1 + hi.1) / 2.0);
    lo = (mid.0 - span / 2.0, mid.1 - span / 2.0);
    hi = (mid.0 + span / 2.0, mid.1 + span / 2.0);
    let top = Frame {
        x0: 20.0,
        y0: 20.0,
        w: 560.0,
        h: 560.0,
        lo,
        hi,
    };
    top.grid(&mut c, (1.0, 1.0));
    top.polyline(&mut c, gt.iter().map(xy), [0, 0, 0]);
    top.polyline(&mut c, est.iter().map(xy), [220, 30, 30]);
    // Axes against time.
    let t0 = gt[0].t.min(est[0].t);
    let ts = |p: &Pose| (p.t - t0).as_secs_f64();
    let all = gt.iter().chain(est.iter());
    let (tlo, thi) = bounds(all.flat_map(|p| {
        [
            (ts(p), p.position.x),
            (ts(p), p.position.y),
            (ts(p), p.position.z),
        ]
    }));
    let side = Frame {
        x0: 620.0,
        y0: 20.0,
        w: 560.0,
        h: 560.0,
        lo: tlo,
        hi: thi,
    };
    side.grid(&mut c, (1.0, 1.0));
    let dark = [[150, 0, 0], [0, 110, 0], [0, 0, 150]];
    let light = [[255, 120, 120], [110, 210, 110], [120, 120, 255]];
    for k in 0..3 {
        side.polyline(&mut c, gt.iter().map(|p| (ts(p), p.position[k])), dark[k]);
        side.polyline(&mut c, est.iter().map(|p| (ts(p), p.position[k])), light[k]);
    }
    std::fs::write(&a.out, crate::png::encode(w as u32, h as u32, &c.rgb))
        .map_err(|e| CliError::output(&a.out, e))?;
    let pairs = metrics::associate(&est, &gt);
    eprintln!(
        "{}: {} estimated vs {} true poses; position RMSE {:.2} cm, ATE {:.2} cm",
        a.out.display(),
        est.len(),
        gt.len(),
        metrics::position_rmse(&pairs) * 100.0,
        metrics::ate_rmse(&pairs) * 100.0
    );
    Ok(())
}
