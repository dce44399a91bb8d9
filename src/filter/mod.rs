//! Event → event stages that decide which events go on: denoising and attention.
//!
//! Every filter passes events on unchanged and in order, and counts the rest as filtered
//! (`items_in == items_out + filtered`).

pub mod apm;
pub mod baf;
