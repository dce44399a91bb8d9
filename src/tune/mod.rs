//! Offline parameter tuning by simulated annealing (paper 002 §V).
//!
//! - [`anneal`]: generic simulated annealing over bounded continuous and integer parameters
//!   (`no_std`), with batch cost evaluation that may run in parallel without changing results.
//! - [`im_params`]: the IM parameters of Table 2 as a vector, the `intrusion` spec of a vector,
//!   and the cost `J = 1 − Accuracy` (Eq. 2) over labelled episodes (`no_std`).
//! - [`parallel`] (`std`): ordered parallel map on scoped threads, a parallel [`BatchCost`].
//! - [`episodes`] (`std`): labelled episodes from disk (the `evstream sim scene` layout) and the
//!   IM cost over them on several threads.
//!
//! `evstream tune --episodes DIR --epochs N --seed S [--out FILE]` runs the whole of it.
//!
//! [`BatchCost`]: anneal::BatchCost

pub mod anneal;
#[cfg(feature = "std")]
pub mod episodes;
pub mod im_params;
#[cfg(feature = "std")]
pub mod parallel;

pub use anneal::{AnnealParams, AnnealResult, BatchCost, Epoch, Param, anneal, anneal_with};
