//! Judging outputs against ground truth: denoising quality, detection confusion, trajectory
//! error. Pure functions over counts and sequences, `no_std`.

pub mod denoise;
pub mod detection;
