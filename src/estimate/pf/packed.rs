//! One step's observations packed column-wise for weighing many particles against them.
//!
//! The KDE likelihood of paper 000 §3.4 (Eq. 9) is evaluated once per particle over every
//! observation: at 64 particles and 50 features that is 3 200 reprojections and exponentials
//! per step, the bulk of the particle filter's update. A [`MatchedObservation`] is a wide
//! record (≈ 250 bytes); this module copies the parts the likelihood reads into one array per
//! component, once per step, so that the per-particle loop runs over contiguous columns and
//! compiles to vector instructions (four observations per AVX2 instruction on CPUs that have
//! it, chosen at run time; the plain build for any other CPU).
//!
//! What is computed is exactly [`MatchedObservation::camera_point`] and the kernel exponent of
//! [`kde`](super::kde) per observation, then [`log_mean_exp`]: only the rounding differs (fused
//! multiply-adds on AVX2 machines).

use alloc::vec;
use alloc::vec::Vec;

use nalgebra::{Matrix3, Vector3};

use super::log_sum_exp::log_mean_exp;
use crate::estimate::vio::MatchedObservation;

/// Depth below which a landmark counts as behind the camera (m).
const MIN_DEPTH: f64 = 0.05;

/// Squared normalised residual charged for a landmark behind the camera.
const BEHIND_R2: f64 = 1e6;

/// A step's observations, one column per component, with their kernel coefficients.
#[derive(Clone, Debug)]
pub struct PackedObservations {
    len: usize,
    /// Landmark, world frame: x, y, z.
    world: [Vec<f64>; 3],
    /// `ΔRᵀ` of the observation (row-major: `q[3 r + c]` is row r, column c).
    rel_rt: [Vec<f64>; 9],
    /// `Δp`, update-time camera frame.
    rel_p: [Vec<f64>; 3],
    /// Observed normalised coordinates.
    u: Vec<f64>,
    v: Vec<f64>,
    /// Kernel scale on squared normalised residuals and log-normaliser.
    scale: Vec<f64>,
    log_norm: Vec<f64>,
    /// Per-observation exponents of the particle being weighed.
    terms: Vec<f64>,
}

impl PackedObservations {
    /// Room for up to `capacity` observations (allocated once, here).
    pub fn new(capacity: usize) -> Self {
        let col = || vec![0.0; capacity];
        PackedObservations {
            len: 0,
            world: [col(), col(), col()],
            rel_rt: core::array::from_fn(|_| col()),
            rel_p: [col(), col(), col()],
            u: col(),
            v: col(),
            scale: col(),
            log_norm: col(),
            terms: col(),
        }
    }

    /// Observations packed.
    pub fn len(&self) -> usize {
        self.len
    }

    /// No observation packed.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Packs `obs` (at most the capacity; the rest are ignored) with their kernel coefficients
    /// `coef[j] = (scale, log_norm)`: the exponent of observation j at squared normalised
    /// residual `r²` is `log_norm − r² · scale`.
    pub fn fill(&mut self, obs: &[MatchedObservation], coef: &[(f64, f64)]) {
        let m = obs.len().min(coef.len()).min(self.u.len());
        for (j, (o, &(scale, log_norm))) in obs.iter().zip(coef).take(m).enumerate() {
            for k in 0..3 {
                self.world[k][j] = o.world[k];
                self.rel_p[k][j] = o.rel_p[k];
            }
            for r in 0..3 {
                for c in 0..3 {
                    // ΔRᵀ[r][c] = ΔR[c][r].
                    self.rel_rt[3 * r + c][j] = o.rel_r[(c, r)];
                }
            }
            self.u[j] = o.uv.0;
            self.v[j] = o.uv.1;
            self.scale[j] = scale;
            self.log_norm[j] = log_norm;
        }
        self.len = m;
    }

    /// The KDE log-likelihood `ln((1/M) Σ_j exp(log_norm_j − r_j² scale_j))` of a camera at
    /// `(r_t, p)` (`r_t` the world → camera rotation), `r_j` each observation's normalised
    /// reprojection residual from the pose at its own time; `−∞` with no observation.
    pub fn log_likelihood(&mut self, r_t: &Matrix3<f64>, p: &Vector3<f64>) -> f64 {
        dispatch!(
            (self, r_t, p);
            ["avx2", "fma"] => Self::log_likelihood_fma;
            else Self::log_likelihood_body
        )
    }

    /// [`log_likelihood`](Self::log_likelihood) compiled for AVX2 and FMA.
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    #[target_feature(enable = "avx2,fma")]
    fn log_likelihood_fma(&mut self, r_t: &Matrix3<f64>, p: &Vector3<f64>) -> f64 {
        self.log_likelihood_body(r_t, p)
    }

    /// The shared body: exponents column-wise, then their log-mean-exp.
    #[inline(always)]
    fn log_likelihood_body(&mut self, r_t: &Matrix3<f64>, p: &Vector3<f64>) -> f64 {
        let m = self.len;
        let r = [
            [r_t[(0, 0)], r_t[(0, 1)], r_t[(0, 2)]],
            [r_t[(1, 0)], r_t[(1, 1)], r_t[(1, 2)]],
            [r_t[(2, 0)], r_t[(2, 1)], r_t[(2, 2)]],
        ];
        let (wx, wy, wz) = (
            &self.world[0][..m],
            &self.world[1][..m],
            &self.world[2][..m],
        );
        let (dx, dy, dz) = (
            &self.rel_p[0][..m],
            &self.rel_p[1][..m],
            &self.rel_p[2][..m],
        );
        let q: [&[f64]; 9] = core::array::from_fn(|k| &self.rel_rt[k][..m]);
        let (u, v) = (&self.u[..m], &self.v[..m]);
        let (scale, log_norm) = (&self.scale[..m], &self.log_norm[..m]);
        let terms = &mut self.terms[..m];
        for j in 0..m {
            // y = R_t (w − p) − Δp: the landmark in the update-time camera, less Δp.
            let (ex, ey, ez) = (wx[j] - p.x, wy[j] - p.y, wz[j] - p.z);
            let yx = r[0][0] * ex + r[0][1] * ey + r[0][2] * ez - dx[j];
            let yy = r[1][0] * ex + r[1][1] * ey + r[1][2] * ez - dy[j];
            let yz = r[2][0] * ex + r[2][1] * ey + r[2][2] * ez - dz[j];
            // c = ΔRᵀ y: in the camera at the observation's time.
            let cx = q[0][j] * yx + q[1][j] * yy + q[2][j] * yz;
            let cy = q[3][j] * yx + q[4][j] * yy + q[5][j] * yz;
            let cz = q[6][j] * yx + q[7][j] * yy + q[8][j] * yz;
            let iz = 1.0 / cz;
            let du = cx * iz - u[j];
            let dv = cy * iz - v[j];
            let r2 = if cz > MIN_DEPTH {
                du * du + dv * dv
            } else {
                BEHIND_R2
            };
            terms[j] = log_norm[j] - r2 * scale[j];
        }
        log_mean_exp(terms)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimate::pf::kde::{Kernel, log_likelihood};
    use crate::rng::SeededRng;
    use nalgebra::{Rotation3, UnitQuaternion};

    fn random_obs(rng: &mut SeededRng, n: usize) -> Vec<MatchedObservation> {
        let mut g = |s: f64| s * (2.0 * rng.unit() - 1.0);
        (0..n)
            .map(|_| MatchedObservation {
                uv: (g(0.5), g(0.4)),
                px: (120.0 + g(100.0), 90.0 + g(80.0)),
                world: Vector3::new(5.0 + g(4.0), 5.0 + g(4.0), g(2.0)),
                world_cov: Matrix3::identity() * 1e-4,
                rel_r: Rotation3::from_euler_angles(g(0.05), g(0.05), g(0.05)).into_inner(),
                rel_p: Vector3::new(g(0.02), g(0.02), g(0.02)),
                slot: None,
                mature: true,
            })
            .collect()
    }

    /// The packed likelihood is the per-observation one of `kde` over
    /// `MatchedObservation::camera_point`, for any count (vector remainders) and with
    /// landmarks behind the camera.
    #[test]
    fn packed_likelihood_equals_the_per_observation_formula() {
        let mut rng = SeededRng::new(3);
        for m in [1usize, 2, 3, 4, 5, 7, 8, 13, 50, 64] {
            let obs = random_obs(&mut rng, m);
            let kernels: Vec<Kernel> = (0..m)
                .map(|j| Kernel::new(1.0 + (j % 5) as f64 * 0.7))
                .collect();
            let focal2 = 200.0f64 * 200.0;
            let coef: Vec<(f64, f64)> = kernels
                .iter()
                .map(|k| (k.inv2h2 * focal2, k.log_norm))
                .collect();
            let mut packed = PackedObservations::new(64);
            packed.fill(&obs, &coef);
            assert_eq!(packed.len(), m);
            for _ in 0..20 {
                let q = UnitQuaternion::from_euler_angles(
                    -1.5 + 0.3 * rng.unit(),
                    0.3 * rng.unit(),
                    6.0 * rng.unit(),
                );
                let p = Vector3::new(5.0 + rng.unit(), 5.0 + rng.unit(), 1.5);
                let r_t = q.to_rotation_matrix().into_inner().transpose();
                let mut r2 = vec![0.0; m];
                let mut behind = 0;
                for (x, o) in r2.iter_mut().zip(&obs) {
                    let c = o.camera_point(&r_t, &p);
                    *x = if c.z > MIN_DEPTH {
                        let (du, dv) = (c.x / c.z - o.uv.0, c.y / c.z - o.uv.1);
                        (du * du + dv * dv) * focal2
                    } else {
                        behind += 1;
                        BEHIND_R2 * focal2
                    };
                }
                let mut scratch = vec![0.0; m];
                let want = log_likelihood(&r2, &kernels, &mut scratch);
                let got = packed.log_likelihood(&r_t, &p);
                let tol = 1e-9 * want.abs().max(1.0);
                assert!(
                    (got - want).abs() <= tol,
                    "m = {m}, {behind} behind: {got} vs {want}"
                );
            }
        }
    }

    #[test]
    fn packing_respects_the_capacity_and_empty_steps() {
        let mut rng = SeededRng::new(5);
        let obs = random_obs(&mut rng, 10);
        let coef = vec![(1.0, 0.0); 10];
        let mut packed = PackedObservations::new(4);
        packed.fill(&obs, &coef);
        assert_eq!(packed.len(), 4);
        packed.fill(&[], &[]);
        assert!(packed.is_empty());
        let ll = packed.log_likelihood(&Matrix3::identity(), &Vector3::zeros());
        assert_eq!(ll, f64::NEG_INFINITY);
    }
}
