//! Judging outputs against ground truth: denoising quality, detection confusion, trajectory
//! error. Pure functions over counts and sequences, `no_std`.

pub mod chi_square;
pub mod denoise;
pub mod detection;
pub mod trajectory;
pub mod trajectory3d;
