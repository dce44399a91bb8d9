//! Event features: surfaces of active events, corner detectors, feature tracking, clustering
//! and intruder detection — the intrusion-monitoring (IM) pipeline of paper 002 §IV.
//!
//! - [`sae`]: per-polarity surfaces of active events and the detectors' 50 ms filter.
//! - [`arc`]: the Arc* circle test shared by both detectors.
//! - [`fa_harris`]: FA-Harris (Li et al., IROS 2019), the IM corner detector.
//! - [`arc_star`]: Arc* (Alzugaray & Chli, RA-L 2018), the fast alternative.
//! - [`tracker`]: asynchronous feature tracking (§IV-A, Algorithm 2) → [`TrackUpdate`]s.
//! - [`cluster`]: asynchronous clustering (§IV-B, Algorithm 3).
//! - [`centroid`]: cluster-centroid tracking and the intruder decision.
//! - [`intrusion`]: Algorithm 1 wired end to end, with 100 ms intruder reports.
//!
//! [`TrackUpdate`]: tracker::TrackUpdate

pub mod arc;
pub mod arc_star;
pub mod centroid;
pub mod cluster;
pub mod fa_harris;
pub mod intrusion;
pub mod sae;
mod spec;
pub mod tracker;

pub use spec::{intrusion_docs, intrusion_params, intrusion_values, register_stages};
