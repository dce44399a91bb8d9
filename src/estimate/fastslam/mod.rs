//! FastSLAM for planar landmark maps: 1.0 and 2.0, with EKF or H∞ landmark filters and the
//! PSO/GA sampling of paper 003 (Ma, Zhang & Ma, "A novel robust approach for SLAM of mobile
//! robot", J. Cent. South Univ. 2014). `no_std` + `alloc`.
//!
//! ## The factorisation
//!
//! FastSLAM is a Rao-Blackwellised particle filter (paper 001, Eq. 2.8): the SLAM posterior
//! over the trajectory and the map factors as
//! `p(s^t, m | z^t, u^t) = p(s^t | z^t, u^t) · Π_k p(m_k | s^t, z^t)` — conditioned on the
//! trajectory the landmarks are independent (paper 003, Eq. 7, with the landmark factors
//! estimated by H∞ filters instead of EKFs). A particle filter estimates the trajectory, and
//! each particle carries one small filter per landmark (2-D mean and 2×2 covariance), `N·K`
//! filters in all, stored in a [`LandmarkMap`] that particles share copy-on-write so that
//! resampling copies pointers, not maps.
//!
//! ## The family
//!
//! | [`Algorithm`] | proposal ([`Proposal`]) | weight | landmark filter |
//! |---|---|---|---|
//! | `fs1` FastSLAM 1.0 | motion model, noise on the control at every control step | `Π_j N(z_j; g(s, μ_j), G_θ Σ_j G_θᵀ + R)` | EKF |
//! | `fs2` FastSLAM 2.0 | Gaussian `N(μ, Σ)`: the motion prediction conditioned on the step's observations (Kalman update of the pose, one observation after the other) | `Π_j N(z_j; ẑ_j, G_s Σ G_sᵀ + G_θ Σ_j G_θᵀ + R)` — the likelihood with the pose marginalised | EKF |
//! | `hinf` H∞ FastSLAM 2.0 (paper 003, Ref. [12]) | as `fs2` | as `fs2` | H∞ ([`hinf`]) |
//! | `pso-hinf` PSO & H∞ FastSLAM 2.0 (paper 003) | as `fs2`, then PSO/GA sampling ([`pso`]) while `N_eff < N/2` | paper 003 Eq. (10): `Π_j N(z_j; g(s, μ_j), G_θ Σ_j G_θᵀ + R)` at the final pose; Eq. (19) for GA particles | H∞ |
//!
//! Landmarks are associated by identity (known data association, as in all of paper 003's
//! simulations; its maximum-likelihood association, Eq. 21, is not implemented). A
//! landmark's first observation initialises it from the particle's pose; it does not change
//! the weight (every particle sees it for the first time at the same step). After every
//! update the filter resamples (systematic, [`resample`]) when
//! `N_eff < resample_threshold · N` ([`FastSlamParams::resample_threshold`], ½ by default).
//!
//! In FastSLAM 2.0 the pose is drawn only when observations arrive; between them each particle
//! carries its predicted mean and the covariance accumulated from the control noise, which is
//! also part of [`FastSlam::estimate`]'s covariance.
//!
//! ```
//! use evstream::estimate::fastslam::{Algorithm, FastSlam, FastSlamParams, Observation};
//! use evstream::estimate::fastslam::model::{MotionModel, predict_observation};
//! use nalgebra::{Matrix2, Vector2, Vector3};
//!
//! let params = FastSlamParams::new(
//!     Algorithm::FastSlam2,
//!     20,
//!     MotionModel::Unicycle,
//!     Matrix2::new(0.01, 0.0, 0.0, 0.001),      // control noise: σ_v = 0.1 m/s, σ_ω ≈ 1.8°/s
//!     Matrix2::new(0.0025, 0.0, 0.0, 0.0003),   // σ_r = 5 cm, σ_b ≈ 1°
//! );
//! let mut slam = FastSlam::new(params, Vector3::zeros(), 7)?;
//! let landmarks = [Vector2::new(5.0, 1.0), Vector2::new(3.0, -4.0)];
//! let mut truth = Vector3::zeros();
//! let u = Vector2::new(1.0, 0.1);
//! for _ in 0..50 {
//!     truth = MotionModel::Unicycle.predict(&truth, &u, 0.1);
//!     let z: Vec<Observation> = landmarks
//!         .iter()
//!         .enumerate()
//!         .map(|(id, m)| {
//!             let p = predict_observation(&truth, m).unwrap();
//!             Observation { range: p.z[0], bearing: p.z[1], id: id as u32 }
//!         })
//!         .collect();
//!     slam.step(&u, 0.1, &z);
//! }
//! let error = (slam.estimate().mean.xy() - truth.xy()).norm();
//! assert!(error < 0.1, "{error}");
//! # Ok::<(), evstream::params::ParamError>(())
//! ```

mod filter;
pub mod hinf;
pub mod landmark;
mod linalg;
pub mod map;
pub mod model;
mod params;
pub mod pso;
pub mod resample;

pub use filter::{FastSlam, FastSlamStats, Particle, PoseEstimate};
pub use hinf::HInfParams;
pub use landmark::Landmark;
pub use map::LandmarkMap;
pub use model::{MotionModel, Observation};
pub use params::{Algorithm, FastSlamParams, LandmarkUpdate, Proposal};
pub use pso::PsoParams;
