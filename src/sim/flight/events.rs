//! Event-level simulation: a DVS (240 × 180 by default) flying through the warehouse. The
//! scene is rendered (ray cast per pixel: nearest checker panel, else floor, walls, ceiling) at
//! `render_hz`; each pixel emits an event whenever its log intensity has moved by the contrast
//! threshold `C` from its reference, with the time of the crossing interpolated linearly
//! between renders (the ESIM scheme of Rebecq et al. 2018), and a refractory period. The
//! events come from the projected edges and texture of the surfaces, so the chain
//! event → corner → track → estimator can run on them.

use alloc::vec;
use alloc::vec::Vec;

use nalgebra::Vector3;

use super::trajectory::Trajectory;
use super::warehouse::Warehouse;
use crate::estimate::camera::PinholeCamera;
use crate::event::{Event, TimeDelta, Timestamp};
use crate::rng::SeededRng;

/// The simulated event sensor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DvsModel {
    /// Renders per second. Default 500 (well under a pixel of motion between renders).
    pub render_hz: f64,
    /// Contrast threshold on log intensity. Default 0.35.
    pub contrast: f64,
    /// Standard deviation of the per-pixel threshold mismatch (fraction of `C`). Default 0.05.
    pub contrast_mismatch: f64,
    /// Refractory period. Default 100 µs.
    pub refractory: TimeDelta,
}

impl Default for DvsModel {
    fn default() -> Self {
        DvsModel {
            render_hz: 500.0,
            contrast: 0.35,
            contrast_mismatch: 0.05,
            refractory: TimeDelta(100),
        }
    }
}

/// Renders the log intensity seen by `camera` at `t` (seconds) into `out` (`width × height`).
/// Panels are only tested on the pixels of their projected bounding box.
pub fn render_log(
    warehouse: &Warehouse,
    trajectory: &Trajectory,
    camera: &PinholeCamera,
    t: f64,
    out: &mut [f64],
    depth: &mut [f64],
) {
    let (w, h) = (usize::from(camera.width), usize::from(camera.height));
    let o = trajectory.position(t, 0);
    let r = trajectory.rotation(t);
    let rm = r.matrix();
    let ray = |x: usize, y: usize| -> Vector3<f64> {
        let d = Vector3::new(
            (x as f64 - camera.cx) / camera.fx,
            (y as f64 - camera.cy) / camera.fy,
            1.0,
        );
        rm * d
    };
    for y in 0..h {
        for x in 0..w {
            let d = ray(x, y);
            let (s, v) = super::warehouse::room_hit(&o, &d);
            out[y * w + x] = v;
            depth[y * w + x] = s;
        }
    }
    let rt = r.inverse();
    for p in &warehouse.panels {
        if (o - p.center).dot(&p.normal) <= 0.0 {
            continue; // seen from behind
        }
        let mut lo = (f64::INFINITY, f64::INFINITY);
        let mut hi = (f64::NEG_INFINITY, f64::NEG_INFINITY);
        let mut behind = 0;
        for c in p.corners() {
            let pc = rt * (c - o);
            if pc.z <= 1e-3 {
                behind += 1;
                continue;
            }
            let (u, v) = (
                camera.fx * pc.x / pc.z + camera.cx,
                camera.fy * pc.y / pc.z + camera.cy,
            );
            lo = (lo.0.min(u), lo.1.min(v));
            hi = (hi.0.max(u), hi.1.max(v));
        }
        let (x0, x1, y0, y1) = if behind == 4 {
            continue;
        } else if behind > 0 {
            (0, w - 1, 0, h - 1) // straddles the image plane: test every pixel
        } else {
            if hi.0 < 0.0 || hi.1 < 0.0 || lo.0 > (w - 1) as f64 || lo.1 > (h - 1) as f64 {
                continue;
            }
            (
                lo.0.max(0.0) as usize,
                (libm::ceil(hi.0).min((w - 1) as f64)) as usize,
                lo.1.max(0.0) as usize,
                (libm::ceil(hi.1).min((h - 1) as f64)) as usize,
            )
        };
        for y in y0..=y1 {
            for x in x0..=x1 {
                let d = ray(x, y);
                if let Some((s, v)) = p.hit(&o, &d) {
                    let k = y * w + x;
                    if s < depth[k] {
                        depth[k] = s;
                        out[k] = v;
                    }
                }
            }
        }
    }
    for v in out.iter_mut() {
        *v = libm::log(*v + 1e-3);
    }
}

/// The events of a flight from `start` for `duration`, sorted by time.
pub fn simulate(
    warehouse: &Warehouse,
    trajectory: &Trajectory,
    camera: &PinholeCamera,
    model: &DvsModel,
    start: Timestamp,
    duration: TimeDelta,
    seed: u64,
) -> Vec<Event> {
    let mut rng = SeededRng::new(seed ^ 0x4456_5321);
    let (w, h) = (usize::from(camera.width), usize::from(camera.height));
    let n = w * h;
    let thresholds: Vec<f64> = (0..n)
        .map(|_| model.contrast * (1.0 + model.contrast_mismatch * rng.normal()).max(0.2))
        .collect();
    let t0 = (start - Timestamp(0)).as_secs_f64();
    let mut prev = vec![0.0; n];
    let mut cur = vec![0.0; n];
    let mut depth = vec![0.0; n];
    render_log(warehouse, trajectory, camera, t0, &mut prev, &mut depth);
    let mut reference = prev.clone();
    let mut last_fire = vec![i64::MIN / 2; n];
    let period = 1.0 / model.render_hz;
    let frames = libm::floor(duration.as_secs_f64() / period) as usize;
    let mut events = Vec::new();
    let mut batch: Vec<Event> = Vec::new();
    for k in 1..=frames {
        let ta = start + TimeDelta(libm::round((k - 1) as f64 * period * 1e6) as i64);
        let tb = start + TimeDelta(libm::round(k as f64 * period * 1e6) as i64);
        render_log(
            warehouse,
            trajectory,
            camera,
            t0 + k as f64 * period,
            &mut cur,
            &mut depth,
        );
        batch.clear();
        let span = (tb - ta).as_micros() as f64;
        for i in 0..n {
            let (a, b) = (prev[i], cur[i]);
            if a == b {
                continue;
            }
            let c = thresholds[i];
            loop {
                let diff = b - reference[i];
                if diff.abs() < c {
                    break;
                }
                let up = diff > 0.0;
                let level = reference[i] + if up { c } else { -c };
                // Where the segment a → b crosses `level`.
                let f = ((level - a) / (b - a)).clamp(0.0, 1.0);
                let t = ta + TimeDelta(libm::round(f * span) as i64);
                reference[i] = level;
                if (t.0 - last_fire[i]) >= model.refractory.as_micros() {
                    last_fire[i] = t.0;
                    batch.push(Event::new(t, (i % w) as u16, (i / w) as u16, up));
                }
            }
        }
        batch.sort_by_key(|e| e.t);
        events.extend_from_slice(&batch);
        core::mem::swap(&mut prev, &mut cur);
    }
    events
}
