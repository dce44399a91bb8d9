//! Synthetic event streams with known content, seeded and reproducible: for tests, benches and
//! for judging algorithms against ground truth.

mod edges;
pub mod flight;
pub mod noise;
pub mod planar;
pub mod scene;

pub use edges::MovingEdges;
pub use scene::{Episode, SceneParams};
