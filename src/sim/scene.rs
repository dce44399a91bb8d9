//! Synthetic intrusion-monitoring episodes like paper 002's (§VI): a hovering camera whose
//! residual vibration makes a static textured scene fire events, intruders — moving silhouettes
//! with swinging limbs — entering and leaving, background-activity noise, and the ground-truth
//! intruder boxes every report period (the same [`Detection`] lines the IM pipeline writes).
//!
//! The events come from a small DVS emulator: each pixel compares its log intensity with the
//! level at its last event and fires one event per contrast threshold `C` crossed, timestamps
//! interpolated linearly within the emulator's time step. The scene is a log-intensity texture
//! of random rectangles and discs (sharp edges and corners), seen through a sub-pixel camera
//! offset (two sinusoids per axis: the hover's vibration), sampled bilinearly. An intruder is a
//! dark body (ellipse), head (disc), two legs and two arms (capsules swinging in antiphase at
//! the gait frequency), anti-aliased over one pixel, walking across the field of view at a
//! speed that takes it from beyond one edge to beyond the other within the episode.
//!
//! Ground truth: at every multiple of the report period within the episode, each intruder whose
//! box overlaps the sensor is labelled with its box clipped to the sensor (centre and size);
//! times with none are labelled `none`.

use alloc::vec;
use alloc::vec::Vec;

use crate::event::{Event, SensorSize, TimeDelta, Timestamp};
use crate::metrics::detection::{Detection, Intruder};
use crate::rng::SeededRng;
use crate::sim::noise;

/// Parameters of a synthetic episode.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SceneParams {
    /// Sensor.
    pub sensor: SensorSize,
    /// Length of the episode.
    pub duration: TimeDelta,
    /// Number of intruders (each crosses the view once, at its own height and time).
    pub intruders: usize,
    /// Vibration amplitude, pixels (per axis).
    pub vibration_px: f64,
    /// Main vibration frequency, Hz (a second component runs at 2.7× with a third of the
    /// amplitude).
    pub vibration_hz: f64,
    /// Contrast threshold `C` in log intensity.
    pub contrast: f64,
    /// Background-activity noise, events per second per pixel.
    pub noise_hz: f64,
    /// Emulator time step.
    pub step: TimeDelta,
    /// Intruder height, pixels (body, head and legs).
    pub intruder_height: f64,
    /// Report (label) period.
    pub period: TimeDelta,
    /// Random seed (texture, motion, intruders, noise).
    pub seed: u64,
}

impl SceneParams {
    /// A DAVIS346 episode of 3 s with `intruders` intruders.
    pub fn new(seed: u64, intruders: usize) -> Self {
        SceneParams {
            sensor: SensorSize::DAVIS346,
            duration: TimeDelta::from_secs(3),
            intruders,
            vibration_px: 0.8,
            vibration_hz: 9.0,
            contrast: 0.2,
            noise_hz: 0.3,
            step: TimeDelta::from_micros(500),
            intruder_height: 60.0,
            period: TimeDelta::from_millis(100),
            seed,
        }
    }

    /// The CLI's episode for `seed`: one intruder for odd seeds, none for even ones.
    pub fn episode(seed: u64) -> Self {
        Self::new(seed, usize::from(seed % 2 == 1))
    }
}

/// A generated episode.
#[derive(Clone, Debug, PartialEq)]
pub struct Episode {
    /// The sensor.
    pub sensor: SensorSize,
    /// Events, sorted by time.
    pub events: Vec<Event>,
    /// Ground truth every report period.
    pub labels: Vec<Detection>,
}

#[derive(Clone, Copy, Debug)]
struct Walker {
    t_enter: f64,
    x0: f64,
    vx: f64,
    y_feet: f64,
    height: f64,
    gait_hz: f64,
    phase: f64,
    level: f64,
}

impl Walker {
    fn hip(&self, t: f64) -> (f64, f64) {
        (
            self.x0 + self.vx * (t - self.t_enter),
            self.y_feet - 0.45 * self.height,
        )
    }

    /// Axis-aligned box `(x0, y0, x1, y1)` holding the silhouette at time `t`.
    fn bbox(&self, t: f64) -> (f64, f64, f64, f64) {
        let (hx, _) = self.hip(t);
        let half = 0.32 * self.height;
        (
            hx - half,
            self.y_feet - self.height,
            hx + half,
            self.y_feet + 1.0,
        )
    }

    /// Coverage (0..1) of pixel centre `(px, py)` by the silhouette at time `t`.
    fn coverage(&self, px: f64, py: f64, t: f64) -> f64 {
        let h = self.height;
        let (hx, hy) = self.hip(t);
        let swing = 0.45 * libm::sin(core::f64::consts::TAU * self.gait_hz * t + self.phase);
        // Body ellipse from hip to shoulders.
        let (bx, by) = (hx, hy - 0.22 * h);
        let (rx, ry) = (0.11 * h, 0.2 * h);
        let (qx, qy) = ((px - bx) / rx, (py - by) / ry);
        let q = libm::sqrt(qx * qx + qy * qy);
        let mut sd = (q - 1.0) * rx.min(ry);
        // Head.
        let (cx, cy) = (hx, hy - 0.5 * h);
        sd = sd.min(libm::hypot(px - cx, py - cy) - 0.08 * h);
        // Legs from the hip, arms from the shoulders: capsules.
        let leg = 0.45 * h;
        let arm = 0.32 * h;
        let shoulder = (hx, hy - 0.38 * h);
        for (origin, len, angle, width) in [
            ((hx, hy), leg, swing, 0.05 * h),
            ((hx, hy), leg, -swing, 0.05 * h),
            (shoulder, arm, -swing * 1.2, 0.035 * h),
            (shoulder, arm, swing * 1.2, 0.035 * h),
        ] {
            let end = (
                origin.0 + len * libm::sin(angle),
                origin.1 + len * libm::cos(angle),
            );
            sd = sd.min(segment_distance((px, py), origin, end) - width);
        }
        (0.5 - sd).clamp(0.0, 1.0)
    }
}

fn segment_distance(p: (f64, f64), a: (f64, f64), b: (f64, f64)) -> f64 {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let len2 = dx * dx + dy * dy;
    let s = if len2 > 0.0 {
        (((p.0 - a.0) * dx + (p.1 - a.1) * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    libm::hypot(p.0 - a.0 - s * dx, p.1 - a.1 - s * dy)
}

const MARGIN: usize = 4;

/// The static scene: log intensity on a grid `MARGIN` pixels larger than the sensor each side.
fn texture(sensor: SensorSize, rng: &mut SeededRng) -> (Vec<f64>, usize) {
    let (w, h) = (
        usize::from(sensor.width()) + 2 * MARGIN,
        usize::from(sensor.height()) + 2 * MARGIN,
    );
    let mut tex = vec![0.0f64; w * h];
    // Smooth shading.
    let (gx, gy) = (rng.normal() * 0.3, rng.normal() * 0.3);
    for y in 0..h {
        for x in 0..w {
            tex[y * w + x] = gx * x as f64 / w as f64 + gy * y as f64 / h as f64;
        }
    }
    let area = (w * h) as f64;
    let shapes = (area / 900.0) as usize + 8;
    for _ in 0..shapes {
        let level = (rng.unit() - 0.5) * 1.6;
        let (cx, cy) = (rng.unit() * w as f64, rng.unit() * h as f64);
        let size = 3.0 + rng.unit() * 18.0;
        if rng.chance(0.6) {
            let (hw, hh) = (size, size * (0.4 + rng.unit()));
            let (x0, x1) = ((cx - hw).max(0.0) as usize, ((cx + hw) as usize).min(w - 1));
            let (y0, y1) = ((cy - hh).max(0.0) as usize, ((cy + hh) as usize).min(h - 1));
            for y in y0..=y1 {
                for x in x0..=x1 {
                    tex[y * w + x] += level;
                }
            }
        } else {
            let r = size * 0.6;
            let (x0, x1) = ((cx - r).max(0.0) as usize, ((cx + r) as usize).min(w - 1));
            let (y0, y1) = ((cy - r).max(0.0) as usize, ((cy + r) as usize).min(h - 1));
            for y in y0..=y1 {
                for x in x0..=x1 {
                    if libm::hypot(x as f64 - cx, y as f64 - cy) <= r {
                        tex[y * w + x] += level;
                    }
                }
            }
        }
    }
    (tex, w)
}

impl SceneParams {
    /// Generates the episode.
    pub fn generate(&self) -> Episode {
        let mut rng = SeededRng::new(self.seed);
        let sensor = self.sensor;
        let (sw, sh) = (usize::from(sensor.width()), usize::from(sensor.height()));
        let (tex, tw) = texture(sensor, &mut rng);
        let duration_s = self.duration.as_secs_f64().max(0.0);
        let phases = [
            rng.unit() * core::f64::consts::TAU,
            rng.unit() * core::f64::consts::TAU,
            rng.unit() * core::f64::consts::TAU,
            rng.unit() * core::f64::consts::TAU,
        ];
        let (a, f) = (self.vibration_px, self.vibration_hz);
        let offset = |t: f64| {
            let w = core::f64::consts::TAU * f * t;
            (
                a * libm::sin(w + phases[0]) + a / 3.0 * libm::sin(2.7 * w + phases[1]),
                a * libm::sin(1.13 * w + phases[2]) + a / 3.0 * libm::sin(2.9 * w + phases[3]),
            )
        };
        let walkers: Vec<Walker> = (0..self.intruders)
            .map(|_| {
                let height = self.intruder_height * (0.85 + 0.3 * rng.unit());
                let half = 0.32 * height;
                let crossing =
                    (sw as f64 + 2.0 * half + 4.0) / (duration_s * (0.55 + 0.3 * rng.unit()));
                let left_to_right = rng.chance(0.5);
                let t_enter = rng.unit() * duration_s * 0.15;
                let y_feet = height + rng.unit() * (sh as f64 - height).max(1.0);
                Walker {
                    t_enter,
                    x0: if left_to_right {
                        -half - 2.0
                    } else {
                        sw as f64 + half + 2.0
                    },
                    vx: if left_to_right { crossing } else { -crossing },
                    y_feet: y_feet.min(sh as f64 - 2.0),
                    height,
                    gait_hz: 1.6 + rng.unit() * 0.8,
                    phase: rng.unit() * core::f64::consts::TAU,
                    level: -1.2 - 0.4 * rng.unit(),
                }
            })
            .collect();

        // Log intensity seen at time t, for every pixel, into `out`.
        let render = |t: f64, out: &mut [f64]| {
            let (ox, oy) = offset(t);
            let (fx, fy) = (ox - libm::floor(ox), oy - libm::floor(oy));
            let (ix, iy) = (libm::floor(ox) as isize, libm::floor(oy) as isize);
            let (w00, w10, w01, w11) = (
                (1.0 - fx) * (1.0 - fy),
                fx * (1.0 - fy),
                (1.0 - fx) * fy,
                fx * fy,
            );
            for y in 0..sh {
                let ty = (y as isize + MARGIN as isize + iy) as usize;
                let row0 = &tex[ty * tw..];
                let row1 = &tex[(ty + 1) * tw..];
                let o = &mut out[y * sw..(y + 1) * sw];
                for (x, v) in o.iter_mut().enumerate() {
                    let tx = (x as isize + MARGIN as isize + ix) as usize;
                    *v = w00 * row0[tx] + w10 * row0[tx + 1] + w01 * row1[tx] + w11 * row1[tx + 1];
                }
            }
            for wk in &walkers {
                let (x0, y0, x1, y1) = wk.bbox(t);
                let (xa, xb) = ((x0 - 1.0).max(0.0), (x1 + 1.0).min(sw as f64 - 1.0));
                let (ya, yb) = ((y0 - 1.0).max(0.0), (y1 + 1.0).min(sh as f64 - 1.0));
                if xa > xb || ya > yb {
                    continue;
                }
                for y in ya as usize..=yb as usize {
                    for x in xa as usize..=xb as usize {
                        let c = wk.coverage(x as f64, y as f64, t);
                        if c > 0.0 {
                            let v = &mut out[y * sw + x];
                            *v = (1.0 - c) * *v + c * wk.level;
                        }
                    }
                }
            }
        };

        let n = sw * sh;
        let mut reference = vec![0.0f64; n];
        let mut prev = vec![0.0f64; n];
        let mut now = vec![0.0f64; n];
        render(0.0, &mut reference);
        prev.copy_from_slice(&reference);
        let step_us = self.step.as_micros().max(1);
        let steps = (self.duration.as_micros().max(0) / step_us) as usize;
        let c = self.contrast;
        let mut events = Vec::new();
        let mut batch: Vec<Event> = Vec::new();
        for k in 1..=steps {
            let t1 = (k as i64 * step_us) as f64 * 1e-6;
            render(t1, &mut now);
            batch.clear();
            let t0_us = (k as i64 - 1) * step_us;
            for p in 0..n {
                let (l0, l1) = (prev[p], now[p]);
                let mut r = reference[p];
                let span = l1 - l0;
                while l1 - r >= c || r - l1 >= c {
                    let on = l1 > r;
                    r += if on { c } else { -c };
                    let frac = if span != 0.0 {
                        ((r - l0) / span).clamp(0.0, 1.0)
                    } else {
                        1.0
                    };
                    let t = t0_us + (frac * step_us as f64) as i64;
                    batch.push(Event::new(
                        Timestamp(t),
                        (p % sw) as u16,
                        (p / sw) as u16,
                        on,
                    ));
                }
                reference[p] = r;
            }
            batch.sort_by_key(|e| e.t);
            events.extend_from_slice(&batch);
            core::mem::swap(&mut prev, &mut now);
        }
        let events: Vec<Event> = noise::add_background_activity(
            &events,
            sensor,
            self.noise_hz,
            Timestamp(0),
            self.duration,
            self.seed ^ 0x5eed,
        )
        .into_iter()
        .map(|l| l.event)
        .collect();

        let mut labels = Vec::new();
        let period = self.period.as_micros().max(1);
        let mut t = period;
        while t <= self.duration.as_micros() {
            let ts = t as f64 * 1e-6;
            let before = labels.len();
            for (i, wk) in walkers.iter().enumerate() {
                let (x0, y0, x1, y1) = wk.bbox(ts);
                let (cx0, cx1) = (x0.max(0.0), x1.min(sw as f64));
                let (cy0, cy1) = (y0.max(0.0), y1.min(sh as f64));
                // Visible if a fifth of its width is on the sensor.
                if cx1 - cx0 >= 0.2 * (x1 - x0) && cy1 > cy0 {
                    labels.push(Detection {
                        t: Timestamp(t),
                        intruder: Some(Intruder {
                            track_id: i as u32,
                            cx: (cx0 + cx1) / 2.0,
                            cy: (cy0 + cy1) / 2.0,
                            w: cx1 - cx0,
                            h: cy1 - cy0,
                        }),
                    });
                }
            }
            if labels.len() == before {
                labels.push(Detection {
                    t: Timestamp(t),
                    intruder: None,
                });
            }
            t += period;
        }
        Episode {
            sensor,
            events,
            labels,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small(seed: u64, intruders: usize) -> SceneParams {
        SceneParams {
            sensor: SensorSize::new(96, 72).unwrap(),
            duration: TimeDelta::from_millis(600),
            intruder_height: 30.0,
            step: TimeDelta::from_micros(1000),
            ..SceneParams::new(seed, intruders)
        }
    }

    #[test]
    fn deterministic_sorted_on_sensor_with_labels_every_period() {
        let p = small(4, 1);
        let a = p.generate();
        assert_eq!(a, p.generate());
        assert!(a.events.windows(2).all(|w| w[0].t <= w[1].t));
        assert!(a.events.iter().all(|e| a.sensor.contains(e.x, e.y)));
        assert!(a.events.len() > 1000, "{}", a.events.len());
        let times: Vec<i64> = a.labels.iter().map(|d| d.t.0).collect();
        assert_eq!(times.first(), Some(&100_000));
        assert!(times.windows(2).all(|w| w[1] - w[0] <= 100_000));
        assert!(a.labels.iter().any(|d| d.intruder.is_some()));
    }

    #[test]
    fn the_intruder_makes_events_inside_its_box() {
        let with = small(5, 1).generate();
        let without = small(5, 0).generate();
        assert!(without.labels.iter().all(|d| d.intruder.is_none()));
        assert!(with.events.len() > without.events.len());
        // Events inside labelled boxes around labelled times: far denser with the intruder.
        let inside = |ep: &Episode, labels: &[Detection]| {
            ep.events
                .iter()
                .filter(|e| {
                    labels
                        .iter()
                        .filter_map(|d| d.intruder.map(|i| (d.t, i)))
                        .any(|(t, i)| {
                            (e.t.0 - t.0).abs() < 50_000
                                && (f64::from(e.x) - i.cx).abs() <= i.w / 2.0
                                && (f64::from(e.y) - i.cy).abs() <= i.h / 2.0
                        })
                })
                .count()
        };
        let a = inside(&with, &with.labels);
        let b = inside(&without, &with.labels);
        assert!(a > 2 * b, "{a} vs {b}");
    }
}
