//! [`StageStats`]: what a stage has taken in, let out and filtered.

use core::ops::{Add, AddAssign};

/// Counts a stage keeps of its own work.
///
/// For a filter (each input leaves unchanged or not at all) conservation holds:
/// `items_in == items_out + filtered`. Stages that transform (one event in, a corner or a track
/// update out) say in their docs what `filtered` counts. Drops are not here: a stage never drops,
/// only queues do, and they count it themselves.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct StageStats {
    /// Items received by `process`.
    pub items_in: u64,
    /// Items emitted by `process` and `flush`.
    pub items_out: u64,
    /// Items the algorithm decided not to pass on.
    pub filtered: u64,
}

impl StageStats {
    /// Counts with all three fields given.
    pub const fn new(items_in: u64, items_out: u64, filtered: u64) -> Self {
        StageStats {
            items_in,
            items_out,
            filtered,
        }
    }

    /// Counts one `process` call of a filtering stage: `seen` items in, `kept` of them passed
    /// on, the rest filtered.
    #[inline]
    pub fn count_filter(&mut self, seen: usize, kept: usize) {
        debug_assert!(kept <= seen);
        self.items_in += seen as u64;
        self.items_out += kept as u64;
        self.filtered += (seen - kept) as u64;
    }

    /// `true` if `items_in == items_out + filtered`.
    pub const fn is_conserved(&self) -> bool {
        self.items_out.checked_add(self.filtered).is_some()
            && self.items_in == self.items_out + self.filtered
    }

    /// Items received but neither emitted nor filtered yet: held inside the stage (for example a
    /// windowed filter's pending window). Zero after `flush` for a conserving stage.
    pub const fn held(&self) -> u64 {
        self.items_in
            .saturating_sub(self.items_out)
            .saturating_sub(self.filtered)
    }

    /// The stats of `self` followed by `next`: input of the first, output of the second,
    /// filtering of both. Conservation of both implies conservation of the sequence.
    pub const fn followed_by(self, next: StageStats) -> StageStats {
        StageStats {
            items_in: self.items_in,
            items_out: next.items_out,
            filtered: self.filtered + next.filtered,
        }
    }
}

impl Add for StageStats {
    type Output = StageStats;
    /// Field-wise sum (the same stage over two runs, or parallel stages).
    fn add(self, rhs: StageStats) -> StageStats {
        StageStats {
            items_in: self.items_in + rhs.items_in,
            items_out: self.items_out + rhs.items_out,
            filtered: self.filtered + rhs.filtered,
        }
    }
}

impl AddAssign for StageStats {
    fn add_assign(&mut self, rhs: StageStats) {
        *self = *self + rhs;
    }
}
