//! Angular velocity of a rotating event camera by contrast maximisation (G. Gallego and
//! D. Scaramuzza, "Accurate Angular Velocity Estimation With an Event Camera", IEEE RA-L 2017,
//! §III): the rotation over a short window of events, directly from the events, without
//! corners or tracks.
//!
//! For a camera rotating at a constant body rate `ω` over the window, an event at bearing `b_k`
//! (undistorted, normalised, `z = 1`) and time `t_k` came from the scene point that the camera
//! saw at bearing `Exp(ω (t_k − t_ref)) b_k` at the reference time `t_ref` (with `R(t) = R(t_ref)
//! Exp(ω (t − t_ref))`, camera → world). Warping every event so (eq. 3) and accumulating them in
//! an image of warped events `I(x; ω) = Σ_k δ(x − x'_k)` (bilinear votes, then a Gaussian blur
//! of `blur_sigma_px`, as in the paper's §III-C) gives a sharp image when `ω` is right and a
//! motion-blurred one otherwise; the estimate maximises the contrast, the image variance
//! `Var(I) = (1/N_p) Σ (I − μ)²` (eq. 5).
//!
//! The optimiser is Nelder–Mead on the three components of `ω`, started at `initial` (zero by
//! default), with an initial simplex of `initial_step` rad/s — derivative-free, so the blur
//! and bilinear voting need no analytic gradient. For windows of a few degrees of rotation the
//! contrast is unimodal around the true rate (checked on synthetic rotations in the tests); a
//! window with more rotation than the scene's texture period can land in a neighbouring
//! optimum, which [`CmaxEstimate::contrast_gain`] helps to spot (a gain near 1 means the events
//! did not sharpen).
//!
//! `no_std` (`alloc`, `libm`); the image buffers are allocated once per call.

use alloc::vec;
use alloc::vec::Vec;

use nalgebra::{Rotation3, Vector3};

use super::camera::PinholeCamera;
use crate::event::{Event, Timestamp};
use crate::params::ParamError;

/// Parameters of [`angular_velocity`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CmaxParams {
    /// Standard deviation of the Gaussian blur of the image of warped events, pixels.
    /// Default 1 (the paper's smoothing).
    pub blur_sigma_px: f64,
    /// Size of the initial Nelder–Mead simplex, rad/s. Default 0.5.
    pub initial_step: f64,
    /// Stop when every simplex vertex is within this of the best, rad/s. Default 1e-4.
    pub tolerance: f64,
    /// Objective evaluations at most. Default 400.
    pub max_evaluations: u32,
    /// Start of the search, rad/s (camera frame). Default zero.
    pub initial: [f64; 3],
}

impl Default for CmaxParams {
    fn default() -> Self {
        CmaxParams {
            blur_sigma_px: 1.0,
            initial_step: 0.5,
            tolerance: 1e-4,
            max_evaluations: 400,
            initial: [0.0; 3],
        }
    }
}

impl CmaxParams {
    /// Checks the documented ranges.
    pub fn validate(&self) -> Result<(), ParamError> {
        for (name, v) in [
            ("blur_sigma_px", self.blur_sigma_px),
            ("initial_step", self.initial_step),
            ("tolerance", self.tolerance),
        ] {
            if !(v > 0.0 && v.is_finite()) {
                return Err(ParamError::new("cmax", name, v, "> 0"));
            }
        }
        if self.max_evaluations < 4 {
            return Err(ParamError::new(
                "cmax",
                "max_evaluations",
                self.max_evaluations,
                "≥ 4",
            ));
        }
        Ok(())
    }
}

/// The result of [`angular_velocity`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CmaxEstimate {
    /// Angular velocity, rad/s, camera frame.
    pub omega: Vector3<f64>,
    /// Image variance at `omega`.
    pub contrast: f64,
    /// Image variance at `ω = 0` (no warp).
    pub contrast_at_zero: f64,
    /// Objective evaluations used.
    pub evaluations: u32,
    /// Duration of the window, s.
    pub duration: f64,
}

impl CmaxEstimate {
    /// `contrast / contrast_at_zero`: how much the warp sharpened the events.
    pub fn contrast_gain(&self) -> f64 {
        self.contrast / self.contrast_at_zero
    }

    /// The rotation over the window, `Exp(ω · duration)`.
    pub fn rotation(&self) -> Rotation3<f64> {
        Rotation3::new(self.omega * self.duration)
    }
}

struct Objective<'a> {
    bearings: &'a [(f64, Vector3<f64>)],
    camera: PinholeCamera,
    image: Vec<f64>,
    tmp: Vec<f64>,
    kernel: Vec<f64>,
    evaluations: u32,
}

impl Objective<'_> {
    fn contrast(&mut self, w: &Vector3<f64>) -> f64 {
        self.evaluations += 1;
        let (wd, ht) = (
            usize::from(self.camera.width),
            usize::from(self.camera.height),
        );
        self.image.iter_mut().for_each(|v| *v = 0.0);
        let c = &self.camera;
        for (dt, b) in self.bearings {
            let r = Rotation3::new(w * *dt);
            let q = r * b;
            if q.z <= 1e-6 {
                continue;
            }
            let x = c.fx * q.x / q.z + c.cx;
            let y = c.fy * q.y / q.z + c.cy;
            if !(x >= 0.0 && y >= 0.0) {
                continue;
            }
            let (ix, iy) = (x as usize, y as usize);
            if ix + 1 >= wd || iy + 1 >= ht {
                continue;
            }
            let (fx, fy) = (x - ix as f64, y - iy as f64);
            let k = iy * wd + ix;
            self.image[k] += (1.0 - fx) * (1.0 - fy);
            self.image[k + 1] += fx * (1.0 - fy);
            self.image[k + wd] += (1.0 - fx) * fy;
            self.image[k + wd + 1] += fx * fy;
        }
        blur(&mut self.image, &mut self.tmp, wd, ht, &self.kernel);
        let n = self.image.len() as f64;
        let mean = self.image.iter().sum::<f64>() / n;
        self.image
            .iter()
            .map(|v| (v - mean) * (v - mean))
            .sum::<f64>()
            / n
    }
}

/// Separable Gaussian blur (zero outside the image).
fn blur(image: &mut [f64], tmp: &mut [f64], w: usize, h: usize, kernel: &[f64]) {
    let r = kernel.len() / 2;
    for y in 0..h {
        for x in 0..w {
            let mut s = 0.0;
            for (i, k) in kernel.iter().enumerate() {
                let xx = x + i;
                if xx >= r && xx - r < w {
                    s += k * image[y * w + xx - r];
                }
            }
            tmp[y * w + x] = s;
        }
    }
    for y in 0..h {
        for x in 0..w {
            let mut s = 0.0;
            for (i, k) in kernel.iter().enumerate() {
                let yy = y + i;
                if yy >= r && yy - r < h {
                    s += k * tmp[(yy - r) * w + x];
                }
            }
            image[y * w + x] = s;
        }
    }
}

/// The angular velocity that maximises the contrast of `events` (one window, in time order)
/// seen by `camera`; see the [module docs](self). `None` for fewer than two events or a window
/// of zero length.
pub fn angular_velocity(
    events: &[Event],
    camera: &PinholeCamera,
    params: &CmaxParams,
) -> Result<Option<CmaxEstimate>, ParamError> {
    params.validate()?;
    let (Some(first), Some(last)) = (events.first(), events.last()) else {
        return Ok(None);
    };
    let duration = (last.t - first.t).as_secs_f64();
    if events.len() < 2 || duration <= 0.0 {
        return Ok(None);
    }
    // Reference time: the middle of the window (the warp is then at most half the rotation).
    let t_ref = Timestamp(first.t.0 + (last.t.0 - first.t.0) / 2);
    let bearings: Vec<(f64, Vector3<f64>)> = events
        .iter()
        .map(|e| {
            let (u, v) = camera.normalize(f64::from(e.x), f64::from(e.y));
            ((e.t - t_ref).as_secs_f64(), Vector3::new(u, v, 1.0))
        })
        .collect();
    let radius = libm::ceil(3.0 * params.blur_sigma_px) as i32;
    let mut kernel: Vec<f64> = (-radius..=radius)
        .map(|i| libm::exp(-0.5 * f64::from(i * i) / (params.blur_sigma_px * params.blur_sigma_px)))
        .collect();
    let ks: f64 = kernel.iter().sum();
    kernel.iter_mut().for_each(|k| *k /= ks);
    let pixels = usize::from(camera.width) * usize::from(camera.height);
    let mut obj = Objective {
        bearings: &bearings,
        camera: *camera,
        image: vec![0.0; pixels],
        tmp: vec![0.0; pixels],
        kernel,
        evaluations: 0,
    };
    let contrast_at_zero = obj.contrast(&Vector3::zeros());
    let start = Vector3::from(params.initial);
    let (omega, contrast) = nelder_mead(&mut obj, start, params);
    Ok(Some(CmaxEstimate {
        omega,
        contrast,
        contrast_at_zero,
        evaluations: obj.evaluations,
        duration,
    }))
}

/// Nelder–Mead maximisation (standard coefficients: reflection 1, expansion 2, contraction ½,
/// shrink ½).
fn nelder_mead(
    obj: &mut Objective<'_>,
    start: Vector3<f64>,
    params: &CmaxParams,
) -> (Vector3<f64>, f64) {
    let mut simplex = [start; 4];
    for (k, v) in simplex.iter_mut().skip(1).enumerate() {
        v[k] += params.initial_step;
    }
    // Values are negated contrasts: minimise.
    let mut f = [0.0; 4];
    for (fv, v) in f.iter_mut().zip(&simplex) {
        *fv = -obj.contrast(v);
    }
    while obj.evaluations < params.max_evaluations {
        // Order best → worst.
        let mut idx = [0usize, 1, 2, 3];
        idx.sort_by(|&a, &b| f[a].total_cmp(&f[b]));
        simplex = idx.map(|i| simplex[i]);
        f = idx.map(|i| f[i]);
        let size = simplex[1..]
            .iter()
            .map(|v| (v - simplex[0]).amax())
            .fold(0.0, f64::max);
        if size < params.tolerance {
            break;
        }
        let centroid = (simplex[0] + simplex[1] + simplex[2]) / 3.0;
        let reflect = centroid + (centroid - simplex[3]);
        let fr = -obj.contrast(&reflect);
        if fr < f[0] {
            let expand = centroid + (centroid - simplex[3]) * 2.0;
            let fe = -obj.contrast(&expand);
            if fe < fr {
                (simplex[3], f[3]) = (expand, fe);
            } else {
                (simplex[3], f[3]) = (reflect, fr);
            }
        } else if fr < f[2] {
            (simplex[3], f[3]) = (reflect, fr);
        } else {
            let contract = if fr < f[3] {
                centroid + (reflect - centroid) * 0.5
            } else {
                centroid + (simplex[3] - centroid) * 0.5
            };
            let fc = -obj.contrast(&contract);
            if fc < f[3].min(fr) {
                (simplex[3], f[3]) = (contract, fc);
            } else {
                for k in 1..4 {
                    simplex[k] = simplex[0] + (simplex[k] - simplex[0]) * 0.5;
                    f[k] = -obj.contrast(&simplex[k]);
                }
            }
        }
    }
    let best = (0..4).min_by(|&a, &b| f[a].total_cmp(&f[b])).unwrap_or(0);
    (simplex[best], -f[best])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SeededRng;

    fn camera() -> PinholeCamera {
        PinholeCamera {
            fx: 200.0,
            fy: 200.0,
            cx: 120.0,
            cy: 90.0,
            distortion: [0.0; 5],
            width: 240,
            height: 180,
        }
    }

    /// The ECD DAVIS240C calibration (strong barrel distortion).
    fn ecd_camera() -> PinholeCamera {
        PinholeCamera {
            fx: 199.09,
            fy: 198.83,
            cx: 132.19,
            cy: 110.71,
            distortion: [-0.368, 0.151, -0.0003, -0.00076, 0.0],
            width: 240,
            height: 180,
        }
    }

    /// Events of a camera rotating at `w` for `secs` in front of random point features (each
    /// a short edge of a few pixels), with `noise_px` of pixel noise.
    fn rotating_scene(
        cam: &PinholeCamera,
        w: Vector3<f64>,
        secs: f64,
        n: usize,
        seed: u64,
    ) -> Vec<Event> {
        let mut rng = SeededRng::new(seed);
        let points: Vec<Vector3<f64>> = (0..150)
            .map(|_| Vector3::new(rng.unit() * 1.6 - 0.8, rng.unit() * 1.2 - 0.6, 1.0))
            .collect();
        let mut out = Vec::with_capacity(n);
        for k in 0..n {
            let t = secs * k as f64 / n as f64;
            let dt = t - 0.5 * secs;
            // b_k = Exp(ω dt)ᵀ b_ref.
            let b_ref = points[(rng.unit() * points.len() as f64) as usize % points.len()];
            let b = Rotation3::new(w * dt).inverse() * b_ref;
            let Some((x, y)) = cam.project(&b) else {
                continue;
            };
            let (x, y) = (x + rng.normal() * 0.3, y + rng.normal() * 0.3);
            if !(1.0..238.0).contains(&x) || !(1.0..178.0).contains(&y) {
                continue;
            }
            out.push(Event {
                t: Timestamp((t * 1e6) as i64),
                x: x.round() as u16,
                y: y.round() as u16,
                polarity: true,
            });
        }
        out
    }

    #[test]
    fn recovers_a_synthetic_rotation() {
        for (seed, cam, w) in [
            (1, camera(), Vector3::new(0.3, -1.0, 0.2)),
            (2, ecd_camera(), Vector3::new(-0.8, 0.1, 0.6)),
        ] {
            let events = rotating_scene(&cam, w, 0.05, 2500, seed);
            let est = angular_velocity(&events, &cam, &CmaxParams::default())
                .unwrap()
                .unwrap();
            let err = (est.omega - w).norm();
            assert!(err < 0.05 * w.norm(), "{:?} vs {w:?}: {err}", est.omega);
            assert!(est.contrast_gain() > 1.5, "{}", est.contrast_gain());
            let angle = est.rotation().angle();
            assert!((angle - w.norm() * est.duration).abs() < 0.1 * angle);
        }
        assert!(
            angular_velocity(&[], &camera(), &CmaxParams::default())
                .unwrap()
                .is_none()
        );
        let bad = CmaxParams {
            blur_sigma_px: 0.0,
            ..CmaxParams::default()
        };
        assert!(angular_velocity(&[], &camera(), &bad).is_err());
    }
}
