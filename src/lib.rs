//! # evstream
//!
//! Event-camera streams for drones: events (`t, x, y, polarity`) carried one by one through a
//! composable graph of perception stages, under a bounded memory and latency budget.
//!
//! An event camera reports brightness changes per pixel, asynchronously, millions per second. A
//! drone has a small computer and hard latency limits. evstream's stages are synchronous,
//! allocation-free in the steady state and exact about time (integer microseconds); the same code
//! runs in tests, on a desktop and, with `default-features = false`, as `no_std` on a flight
//! controller.
//!
//! ```
//! use evstream::event::SensorSize;
//! use evstream::filter::baf::{BackgroundActivity, BafParams};
//! use evstream::io::ecd::EcdReader;
//! use evstream::stage::Stage;
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let text = "1.000000 10 10 1\n1.000500 11 10 0\n1.900000 50 50 1\n";
//! let mut baf = BackgroundActivity::new(SensorSize::DAVIS240, BafParams::default())?;
//! let mut kept = Vec::new();
//! for packet in EcdReader::new(text.as_bytes()) {
//!     baf.process(&packet?, &mut kept);
//! }
//! baf.flush(&mut kept);
//! assert_eq!(kept.len(), 1); // only the event with a neighbour 500 µs before it
//! # Ok(())
//! # }
//! ```
//!
//! ## Layers
//!
//! - [`event`]: the data model and validation.
//! - [`stage`]: the [`Stage`](stage::Stage) contract and composition.
//! - [`filter`]: event → event stages (denoising).
//! - [`spec`]: pipelines from text (`"baf(window_us=2000)"`), as the CLI builds them.
//! - [`estimate`]: state estimation (filters over IMU and features; FastSLAM for planar
//!   landmark maps).
//! - [`metrics`]: judging outputs against ground truth (trajectory RMSE, NEES, chi-square).
//! - [`sim`]: synthetic event streams with known content; planar SLAM logs and scenarios.
//! - [`rng`]: the seeded random source everything random uses.
//! - [`tune`]: offline parameter tuning by simulated annealing (paper 002 §V).
//! - [`io`] (`std`): readers and writers of recording formats (AEDAT4, EVT 2.0/3.0, DAT, CSV,
//!   ECD text), [`io::open`] with format detection.
//! - [`runtime`] (`runtime`): queues with declared backpressure, threaded and tokio pipelines.
//! - `testing` (feature `testing`): the property harness every stage passes.
//!
//! ## Features
//!
//! `std`, `runtime` and `cli` are on by default. Without them the crate is `#![no_std]` + `alloc`.

#![cfg_attr(not(feature = "std"), no_std)]
#![warn(missing_docs, missing_debug_implementations, unreachable_pub)]

extern crate alloc;

pub mod estimate;
pub mod event;
pub mod features;
pub mod filter;
#[cfg(feature = "std")]
pub mod io;
pub mod metrics;
pub mod params;
pub mod rng;
#[cfg(feature = "runtime")]
pub mod runtime;
pub mod sim;
pub mod spec;
pub mod stage;
#[cfg(feature = "testing")]
pub mod testing;
pub mod tune;
