//! Synthetic event streams with known content, seeded and reproducible: for tests, benches and
//! for judging algorithms against ground truth.

mod edges;
pub mod noise;

pub use edges::MovingEdges;
pub mod scene;

pub use scene::{Episode, SceneParams};
