//! Event → event stages that decide which events go on: denoising, attention and sampling.
//!
//! Every filter passes events on unchanged and in order, and counts the rest as filtered
//! (`items_in == items_out + filtered`).

pub mod apm;
pub mod baf;
pub mod saliency;
