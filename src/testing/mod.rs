//! The property harness every stage passes (feature `testing`), and the bodies of the fuzz
//! targets, so that `cargo test` runs them over the seed corpus too.
//!
//! [`StageHarness`] takes a constructor and an input and checks, over proptest-generated splits
//! of the input into packets (empty packets included):
//!
//! - **packetisation invariance**: output and stats equal those of the whole input as one packet;
//! - **order**: output timestamps never decrease when input timestamps do not;
//! - **conservation**: after `flush`, `items_in` is the input length, `items_out` the output
//!   length, and — for filters — `items_in == items_out + filtered`;
//! - for filters ([`StageHarness::check_filter`]): the output is a subsequence of the input.
//!
//! ```
//! use evstream::event::SensorSize;
//! use evstream::filter::baf::{BackgroundActivity, BafParams};
//! use evstream::sim::MovingEdges;
//! use evstream::testing::StageHarness;
//!
//! let sensor = SensorSize::new(32, 24).unwrap();
//! let input = MovingEdges::new(sensor, evstream::event::TimeDelta::from_millis(20), 1).generate();
//! StageHarness::new(|| BackgroundActivity::new(sensor, BafParams::default()).unwrap())
//!     .cases(16)
//!     .check_filter(&input);
//! ```

pub mod fuzz;
mod pass_through;
mod strategies;

use std::fmt::Debug;

use proptest::prelude::*;
use proptest::test_runner::{Config, TestCaseError, TestRunner};

pub use pass_through::PassThrough;
pub use strategies::{clustered_events, packet_cuts};

use crate::event::Timed;
use crate::stage::{Stage, StageStats};

/// Checks the stage contract on one input; see the [module docs](self).
#[derive(Debug, Clone)]
pub struct StageHarness<F> {
    make: F,
    cases: u32,
    max_packets: usize,
}

impl<F> StageHarness<F> {
    /// A harness building a fresh stage with `make` for every run.
    pub fn new(make: F) -> Self {
        StageHarness {
            make,
            cases: 64,
            max_packets: 24,
        }
    }

    /// Number of random packetisations tried (default 64).
    pub fn cases(mut self, cases: u32) -> Self {
        self.cases = cases;
        self
    }

    /// Largest number of packets in one random split (default 24).
    pub fn max_packets(mut self, packets: usize) -> Self {
        self.max_packets = packets.max(1);
        self
    }
}

/// Runs `input` through a fresh stage cut at `cuts` (sorted positions), then flushes.
fn run_split<S: Stage>(stage: &mut S, input: &[S::In], cuts: &[usize]) -> Vec<S::Out> {
    let mut out = Vec::new();
    let mut prev = 0;
    for &c in cuts.iter().chain(std::iter::once(&input.len())) {
        let c = c.clamp(prev, input.len());
        stage.process(&input[prev..c], &mut out);
        prev = c;
    }
    stage.flush(&mut out);
    out
}

fn non_decreasing<T: Timed>(items: &[T]) -> bool {
    items.windows(2).all(|w| w[0].time() <= w[1].time())
}

impl<S, F> StageHarness<F>
where
    F: Fn() -> S,
    S: Stage,
    S::In: Timed + Clone + Debug,
    S::Out: Timed + PartialEq + Debug,
{
    /// Checks invariance, order and the in/out counts. Panics with the smallest failing split.
    pub fn check(&self, input: &[S::In]) {
        self.run(input, false, |_, _| Ok(()));
    }

    fn run(
        &self,
        input: &[S::In],
        conserve: bool,
        extra: impl Fn(&[S::In], &[S::Out]) -> Result<(), TestCaseError>,
    ) {
        let mut reference_stage = (self.make)();
        let reference = run_split(&mut reference_stage, input, &[]);
        let reference_stats = reference_stage.stats();
        let check_counts = |stats: &StageStats, out: &[S::Out]| -> Result<(), TestCaseError> {
            prop_assert_eq!(
                stats.items_in,
                input.len() as u64,
                "items_in is not the input length"
            );
            prop_assert_eq!(
                stats.items_out,
                out.len() as u64,
                "items_out is not the output length"
            );
            if conserve {
                prop_assert!(
                    stats.is_conserved(),
                    "conservation broken: {:?} (in != out + filtered)",
                    stats
                );
            }
            Ok(())
        };
        if let Err(e) = check_counts(&reference_stats, &reference).and(extra(input, &reference)) {
            panic!("stage contract violated: {e}");
        }
        if non_decreasing(input) {
            assert!(
                non_decreasing(&reference),
                "stage contract violated: output times decrease though input times do not"
            );
        }
        // Packets of one item each: the finest split.
        let singles: Vec<usize> = (0..input.len()).collect();
        let mut stage = (self.make)();
        let out = run_split(&mut stage, input, &singles);
        assert!(
            out == reference,
            "stage contract violated: one-item packets change the output"
        );
        assert_eq!(
            stage.stats(),
            reference_stats,
            "one-item packets change the stats"
        );

        let mut runner = TestRunner::new(Config {
            cases: self.cases,
            failure_persistence: None,
            ..Config::default()
        });
        let result = runner.run(&packet_cuts(input.len(), self.max_packets), |cuts| {
            let mut stage = (self.make)();
            let out = run_split(&mut stage, input, &cuts);
            prop_assert!(
                out == reference,
                "output differs from the one-packet reference"
            );
            prop_assert_eq!(
                stage.stats(),
                reference_stats,
                "stats differ from the reference"
            );
            Ok(())
        });
        if let Err(e) = result {
            panic!("stage contract violated: packetisation invariance: {e}");
        }
    }
}

impl<S, F, T> StageHarness<F>
where
    F: Fn() -> S,
    S: Stage<In = T, Out = T>,
    T: Timed + Clone + PartialEq + Debug,
{
    /// [`check`](Self::check) plus the filter properties: conservation and output a subsequence
    /// of the input.
    pub fn check_filter(&self, input: &[T]) {
        self.run(input, true, |input, out| {
            let mut rest = input.iter();
            for (i, item) in out.iter().enumerate() {
                prop_assert!(
                    rest.any(|x| x == item),
                    "output item {} ({:?}) is not from the input in order",
                    i,
                    item
                );
            }
            Ok(())
        });
    }
}
