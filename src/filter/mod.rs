//! Event → event stages that decide which events go on: denoising, attention and sampling.
//!
//! Every filter passes events on unchanged and in order, and counts the rest as filtered
//! (`items_in == items_out + filtered`).
//!
//! The denoisers, from cheapest to most selective:
//!
//! | stage | keeps an event if | reference |
//! |---|---|---|
//! | [`refractory`] | its pixel was silent for `period` | libcaer / DV `DVSNoiseFilter` |
//! | [`hot_pixel`] | its pixel was not learned as hot | libcaer / DV `DVSNoiseFilter` |
//! | [`baf`] | one of 8 neighbours fired within `window` | dv-processing, event for event |
//! | [`knoise`] | a column/row memory cell within ±1 holds a recent same-polarity event | dv-processing, event for event |
//! | [`stcf`] | `k` neighbours fired within `window` (optionally same polarity) | jAER (Guo & Delbruck 2023) |
//! | [`femf8n`] | its 8-neighbourhood matches across adjacent windows (Hamming distance) | paper 004 |

pub mod apm;
pub mod baf;
pub mod femf8n;
mod grid;
pub mod hot_pixel;
mod keep;
pub mod knoise;
pub mod refractory;
pub mod saliency;
pub mod stcf;
