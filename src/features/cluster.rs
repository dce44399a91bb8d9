//! Asynchronous event-based clustering (paper 002 §IV-B, Algorithm 3): groups the events of
//! moving objects by spatio-temporal proximity, with no prior on their number or shape.
//!
//! A buffer `B^C` holds the `n^C` most recent events; `τ^C` is the time of its oldest. A cluster
//! `c` has a centroid `μ_c` (the mean of its events), a weighted moving average `μ̂_c` used for
//! association, and the list `L_c^E` of its events still in `B^C`. Per event `e` at `x = (u, v)`:
//!
//! 1. `Update`: `e` enters `B^C`; when it holds more than `n^C` events the oldest leaves, and
//!    with it its cluster's membership (`Forget`: an event leaves its cluster exactly when it
//!    leaves the buffer, so `L_c^E` holds `c`'s events with timestamp ≥ `τ^C`); a cluster whose
//!    list empties is removed.
//! 2. `GetProximity`: `c` is close to `e` if the Manhattan distance from `x` to `μ̂_c`, or to one
//!    of `κ` members of `L_c^E` drawn at random (seeded, with replacement; all of them when
//!    `|L_c^E| ≤ κ`), is below `r` (strictly). The search stops at the first close member.
//! 3. No close cluster → a new cluster holds `e`; one → `e` joins it; several → they merge
//!    (into the oldest, so its id lives on) and `e` joins the result.
//!
//! Joining: `L_c^E` gains `e`, `μ_c = (n_c μ_c + x)/(n_c + 1)` (kept as exact integer sums), and
//! `μ̂_c = α x + (1 − α) μ̂_c`. **The paper writes `μ̂_c = (α x + (1 − α) μ̂_c)/2`; the halving is
//! dropped here**: its weights sum to ½, so the average's fixed point for events at a fixed `x`
//! is `α x/(1 + α)` — for α = 0.7, 41 % of the way from the image origin to the object — and the
//! average would drift toward the origin instead of following the contour. With weights summing
//! to 1 it is the exponential moving average the text describes ("more weight to the new
//! events", α > 0.5). A new cluster starts with `μ̂_c = x`; a merge takes the members' size-weighted
//! average of `μ̂`.
//!
//! Defaults: `κ = 100` (the paper's), `α = 0.7` (the paper: "typically α > 0.5"), `n^C = 100`
//! and `r = 8` (Table 2 search spaces [20, 200] and [1, 50]).
//!
//! **Search** ([`ProximitySearch`]): `GetProximity` only has to look at clusters that can be
//! close. Every cluster keeps a box `H_c` holding all its members (it only grows while the cluster
//! lives), and `μ̂_c` lies in it (a convex combination of member positions, and merges average
//! two points of boxes that the merged box holds). So a close cluster has `H_c` within Manhattan
//! distance `< r` of `x`, hence `x` inside `H_c` grown by `r − 1` on every side (by `r` here, so that
//! the rounding of `μ̂` a hair outside the box cannot matter). By default a coarse grid (cells of
//! a power of two ≥ `2r` pixels) lists, per cell, the clusters whose grown box overlaps it (registrations only added as boxes grow; entries of removed clusters are
//! dropped lazily). The event's cell gives the candidates, which are sorted by slot and
//! deduplicated, then tested exactly as the linear scan over all of `Θ^C` tests them, in the same
//! (slot) order — so the member draws consume the seeded generator identically and the output is
//! the same event for event (checked against [`ProximitySearch::Linear`] in the tests).

use alloc::collections::VecDeque;
use alloc::vec::Vec;

use crate::event::{Event, Timestamp};
use crate::params::ParamError;
use crate::rng::SeededRng;
use crate::stage::{Stage, StageStats};

/// Parameters of [`Clusterer`] (paper 002 §IV-B).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClusterParams {
    /// `n^C`: events in the clustering buffer. Spec name `n`; default 100; Table 2 [20, 200].
    /// Must be ≥ 1.
    pub buffer: usize,
    /// `r`: Manhattan radius of event–cluster proximity (pixels, strict). Spec name `r`;
    /// default 8; Table 2 [1, 50]. Must be ≥ 1.
    pub radius: u32,
    /// `κ`: members sampled per cluster. Spec name `kappa`; default 100 (the paper's).
    pub samples: usize,
    /// `α`: weight of the new event in the moving average. Spec name `alpha`; default 0.7.
    /// Must be in [0, 1].
    pub alpha: f64,
    /// Seed of the member sampling. Spec name `seed`; default 1.
    pub seed: u64,
}

impl Default for ClusterParams {
    fn default() -> Self {
        ClusterParams {
            buffer: 100,
            radius: 8,
            samples: 100,
            alpha: 0.7,
            seed: 1,
        }
    }
}

impl ClusterParams {
    /// Checks the ranges documented on each field.
    pub fn validate(&self) -> Result<(), ParamError> {
        if self.buffer == 0 {
            return Err(ParamError::new("cluster", "n", self.buffer, ">= 1"));
        }
        if self.radius == 0 {
            return Err(ParamError::new("cluster", "r", self.radius, ">= 1"));
        }
        if !(0.0..=1.0).contains(&self.alpha) {
            return Err(ParamError::new("cluster", "alpha", self.alpha, "[0, 1]"));
        }
        Ok(())
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Member {
    seq: u64,
    x: u16,
    y: u16,
}

/// How [`Clusterer`] finds the clusters to test for proximity (the answer is the same; see the
/// [module docs](self)).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ProximitySearch {
    /// A coarse grid of cells listing the clusters whose box, grown by `r`, overlaps them.
    #[default]
    Grid,
    /// Every live cluster, in slot order (the direct reading of Algorithm 3).
    Linear,
}

/// Cell range `(cx0, cy0, cx1, cy1)` (inclusive) a cluster is registered in; `cx0 > cx1` for none.
type CellRange = (u32, u32, u32, u32);

const NO_CELLS: CellRange = (1, 1, 0, 0);

/// Cells per side of the grid (a power of two). Cell coordinates wrap around: cells `GRID`
/// apart share a list, which only adds candidates that the exact test then rejects (sensors up
/// to `GRID` cells across — 1024 px at the default `r` — see no sharing).
const GRID: u32 = 64;

/// The grid of [`ProximitySearch::Grid`]: `GRID × GRID` cells of `1 << shift` pixels, wrapping
/// around.
#[derive(Clone, Debug, Default)]
struct Grid {
    shift: u32,
    /// `(slot, id)` of the clusters registered in each cell; stale entries (removed clusters,
    /// reused slots) are skipped and dropped lazily.
    cells: Vec<Vec<(u32, u32)>>,
}

impl Grid {
    fn new(radius: u32) -> Self {
        let size = (2 * radius).max(8).next_power_of_two();
        let mut cells = Vec::new();
        cells.resize_with((GRID * GRID) as usize, Vec::new);
        Grid {
            shift: size.trailing_zeros(),
            cells,
        }
    }

    /// The cells covering the box `hull` grown by `grow` pixels on every side, in unwrapped
    /// cell coordinates, at most `GRID` cells across (that covers every wrapped cell).
    fn range(&self, hull: (u16, u16, u16, u16), grow: u32) -> CellRange {
        let (x0, y0, x1, y1) = hull;
        let (cx0, cy0) = (
            u32::from(x0).saturating_sub(grow) >> self.shift,
            u32::from(y0).saturating_sub(grow) >> self.shift,
        );
        (
            cx0,
            cy0,
            ((u32::from(x1) + grow) >> self.shift).min(cx0 + GRID - 1),
            ((u32::from(y1) + grow) >> self.shift).min(cy0 + GRID - 1),
        )
    }

    #[inline]
    fn cell(cx: u32, cy: u32) -> usize {
        ((cy % GRID) * GRID + cx % GRID) as usize
    }

    /// Registers `(slot, id)` in the cells of `new` that are not in `old`.
    fn register(&mut self, slot: usize, id: u32, old: CellRange, new: CellRange, probes: &[Probe]) {
        for cy in new.1..=new.3 {
            for cx in new.0..=new.2 {
                if cx >= old.0 && cx <= old.2 && cy >= old.1 && cy <= old.3 {
                    continue;
                }
                let cell = &mut self.cells[Self::cell(cx, cy)];
                if cell.len() == cell.capacity() {
                    // Before growing, drop the entries of removed clusters: a cell holds at most
                    // about twice the entries of live clusters registered in it.
                    cell.retain(|&(s, i)| probes[s as usize].is_cluster(i));
                }
                cell.push((slot as u32, id));
            }
        }
    }

    /// The live clusters registered in the cell of `(x, y)`, into `out` (unsorted, possibly
    /// repeated); drops stale entries on the way.
    #[inline]
    fn candidates(&mut self, x: u16, y: u16, probes: &[Probe], out: &mut Vec<usize>) {
        let cell =
            &mut self.cells[Self::cell(u32::from(x) >> self.shift, u32::from(y) >> self.shift)];
        cell.retain(|&(s, i)| {
            let live = probes[s as usize].is_cluster(i);
            if live {
                out.push(s as usize);
            }
            live
        });
    }
}

/// One cluster of [`Clusterer`].
#[derive(Clone, Debug, Default)]
pub struct Cluster {
    id: u32,
    born: Timestamp,
    last: Timestamp,
    live: bool,
    sum_x: u64,
    sum_y: u64,
    mavg: (f64, f64),
    /// A box holding every member (it grows with joins and merges and never shrinks while the
    /// cluster lives, so it may hold departed members too): a quick rejection test.
    hull: (u16, u16, u16, u16),
    /// The grid cells it is registered in ([`ProximitySearch::Grid`]).
    cells: CellRange,
    members: VecDeque<Member>,
}

impl Cluster {
    /// Its identity (unique within a clusterer, never reused; a merge keeps the oldest's).
    pub fn id(&self) -> u32 {
        self.id
    }

    /// When it was created.
    pub fn born(&self) -> Timestamp {
        self.born
    }

    /// Time of the last event that joined it.
    pub fn last_update(&self) -> Timestamp {
        self.last
    }

    /// `n_c`: its events still in the buffer.
    pub fn len(&self) -> usize {
        self.members.len()
    }

    /// `true` if it holds no event (never for a live cluster).
    pub fn is_empty(&self) -> bool {
        self.members.is_empty()
    }

    /// `μ_c`: the mean position of its events, pixels.
    pub fn centroid(&self) -> (f64, f64) {
        let n = self.members.len().max(1) as f64;
        (self.sum_x as f64 / n, self.sum_y as f64 / n)
    }

    /// `μ̂_c`: the weighted moving average used for association.
    pub fn moving_average(&self) -> (f64, f64) {
        self.mavg
    }

    /// Bounding box of its events: `(min_x, min_y, max_x, max_y)`.
    pub fn bbox(&self) -> (u16, u16, u16, u16) {
        let mut b = (u16::MAX, u16::MAX, 0, 0);
        for m in &self.members {
            b = (b.0.min(m.x), b.1.min(m.y), b.2.max(m.x), b.3.max(m.y));
        }
        b
    }

    /// Positions of its events, oldest first.
    pub fn positions(&self) -> impl Iterator<Item = (u16, u16)> + '_ {
        self.members.iter().map(|m| (m.x, m.y))
    }
}

/// What the proximity test reads first of each slot, kept apart from [`Cluster`] so that the
/// scan over `Θ^C` runs through one small contiguous array (mirrors the slot's cluster).
#[derive(Clone, Copy, Debug, Default)]
struct Probe {
    mavg: (f64, f64),
    hull: (u16, u16, u16, u16),
    id: u32,
    live: bool,
}

impl Probe {
    #[inline]
    fn is_cluster(&self, id: u32) -> bool {
        self.live && self.id == id
    }
}

#[derive(Clone, Copy, Debug)]
struct Entry {
    seq: u64,
    slot: usize,
}

/// The clustering of Algorithm 3. See the [module docs](self).
#[derive(Clone, Debug)]
pub struct Clusterer {
    params: ClusterParams,
    search: ProximitySearch,
    grid: Grid,
    buffer: VecDeque<Entry>,
    oldest_t: VecDeque<Timestamp>,
    slots: Vec<Cluster>,
    probes: Vec<Probe>,
    free: Vec<usize>,
    close: Vec<usize>,
    /// Second buffer of `close` (scratch of the grid search).
    scratch_close: Vec<usize>,
    /// Slots whose members are to be checked (scratch of `add`).
    maybe: Vec<usize>,
    scratch: VecDeque<Member>,
    rng: SeededRng,
    seq: u64,
    next_id: u32,
    deaths: u64,
}

fn manhattan(ax: u16, ay: u16, bx: u16, by: u16) -> u32 {
    u32::from(ax.abs_diff(bx)) + u32::from(ay.abs_diff(by))
}

impl Clusterer {
    /// A clusterer; fails if `params` are out of range.
    pub fn new(params: ClusterParams) -> Result<Self, ParamError> {
        Self::with_search(params, ProximitySearch::default())
    }

    /// A clusterer that finds proximity candidates by `search` (the output does not depend on
    /// it); fails if `params` are out of range.
    pub fn with_search(params: ClusterParams, search: ProximitySearch) -> Result<Self, ParamError> {
        params.validate()?;
        Ok(Clusterer {
            params,
            search,
            grid: Grid::new(params.radius),
            buffer: VecDeque::with_capacity(params.buffer + 1),
            oldest_t: VecDeque::with_capacity(params.buffer + 1),
            slots: Vec::new(),
            probes: Vec::new(),
            free: Vec::new(),
            close: Vec::new(),
            scratch_close: Vec::new(),
            maybe: Vec::new(),
            scratch: VecDeque::new(),
            rng: SeededRng::new(params.seed),
            seq: 0,
            next_id: 0,
            deaths: 0,
        })
    }

    /// The parameters in use.
    pub fn params(&self) -> ClusterParams {
        self.params
    }

    /// How proximity candidates are found.
    pub fn search(&self) -> ProximitySearch {
        self.search
    }

    /// `τ^C`: the time of the oldest event in the buffer.
    pub fn horizon(&self) -> Option<Timestamp> {
        self.oldest_t.front().copied()
    }

    /// The cluster in `slot` (as returned by [`add`](Self::add)), if live.
    pub fn get(&self, slot: usize) -> Option<&Cluster> {
        self.slots.get(slot).filter(|c| c.live)
    }

    /// Clusters removed so far (emptied by `Forget` or merged into another). A slot is only
    /// reused after its cluster was removed, so while this count stands still every live
    /// cluster keeps its slot.
    pub fn deaths(&self) -> u64 {
        self.deaths
    }

    /// The live clusters with their slots (`Θ^C`).
    pub fn clusters(&self) -> impl Iterator<Item = (usize, &Cluster)> + '_ {
        self.slots.iter().enumerate().filter(|(_, c)| c.live)
    }

    /// The member part of `GetProximity` for a cluster whose moving average is not close to
    /// `(x, y)` but whose hull is.
    fn members_close(&mut self, slot: usize, x: u16, y: u16) -> bool {
        let r = self.params.radius;
        let c = &self.slots[slot];
        let n = c.members.len();
        if n <= self.params.samples {
            // All of them; newest first, as recent events lie nearest (the answer is the same).
            let (a, b) = c.members.as_slices();
            return b
                .iter()
                .rev()
                .chain(a.iter().rev())
                .any(|m| manhattan(m.x, m.y, x, y) < r);
        }
        // κ members at random (with replacement), seeded: deterministic per stream.
        for _ in 0..self.params.samples {
            let k = self.rng.below(n as u64) as usize;
            let m = self.slots[slot].members[k];
            if manhattan(m.x, m.y, x, y) < r {
                return true;
            }
        }
        false
    }

    fn evict_oldest(&mut self) {
        let Some(old) = self.buffer.pop_front() else {
            return;
        };
        self.oldest_t.pop_front();
        let c = &mut self.slots[old.slot];
        let m = c.members.pop_front();
        debug_assert_eq!(m.map(|m| m.seq), Some(old.seq));
        if let Some(m) = m {
            c.sum_x -= u64::from(m.x);
            c.sum_y -= u64::from(m.y);
        }
        if c.members.is_empty() {
            c.live = false;
            self.probes[old.slot].live = false;
            self.deaths += 1;
            self.free.push(old.slot);
        }
    }

    fn merge_into(&mut self, target: usize, other: usize) {
        let (a, b) = if target < other {
            let (lo, hi) = self.slots.split_at_mut(other);
            (&mut lo[target], &mut hi[0])
        } else {
            let (lo, hi) = self.slots.split_at_mut(target);
            (&mut hi[0], &mut lo[other])
        };
        let (na, nb) = (a.members.len() as f64, b.members.len() as f64);
        a.mavg = (
            (a.mavg.0 * na + b.mavg.0 * nb) / (na + nb),
            (a.mavg.1 * na + b.mavg.1 * nb) / (na + nb),
        );
        a.sum_x += b.sum_x;
        a.sum_y += b.sum_y;
        a.hull = (
            a.hull.0.min(b.hull.0),
            a.hull.1.min(b.hull.1),
            a.hull.2.max(b.hull.2),
            a.hull.3.max(b.hull.3),
        );
        a.last = a.last.max(b.last);
        // Both lists are in buffer order; keep the merge in buffer order (eviction pops fronts).
        self.scratch.clear();
        while let (Some(p), Some(q)) = (a.members.front(), b.members.front()) {
            let m = if p.seq < q.seq {
                a.members.pop_front()
            } else {
                b.members.pop_front()
            };
            self.scratch.extend(m);
        }
        self.scratch.extend(a.members.drain(..));
        self.scratch.extend(b.members.drain(..));
        core::mem::swap(&mut a.members, &mut self.scratch);
        b.live = false;
        self.probes[other].live = false;
        self.deaths += 1;
        b.sum_x = 0;
        b.sum_y = 0;
        self.free.push(other);
        for e in self.buffer.iter_mut() {
            if e.slot == other {
                e.slot = target;
            }
        }
    }

    /// Processes one event (Algorithm 3); returns the slot of the cluster it joined.
    pub fn add(&mut self, e: &Event) -> usize {
        // 1. Update the buffer; Forget what leaves it.
        let seq = self.seq;
        self.seq += 1;
        if self.buffer.len() >= self.params.buffer {
            self.evict_oldest();
        }
        // 2. GetProximity over Θ^C.
        // First the cheap tests over the compact probes: close to the moving average, or the
        // Manhattan distance to the box holding every member (a lower bound of the distance to
        // any member) below r; then the members of the latter, in slot order (the order in which
        // the member sampling draws from the seeded generator).
        self.close.clear();
        self.maybe.clear();
        let r = self.params.radius;
        let (fx, fy) = (f64::from(e.x), f64::from(e.y));
        let (x, y) = (e.x, e.y);
        let test = |slot: usize, p: &Probe, close: &mut Vec<usize>, maybe: &mut Vec<usize>| {
            if libm::fabs(p.mavg.0 - fx) + libm::fabs(p.mavg.1 - fy) < f64::from(r) {
                close.push(slot);
                return;
            }
            let (x0, y0, x1, y1) = p.hull;
            let dx = u32::from(x0.saturating_sub(x)) + u32::from(x.saturating_sub(x1));
            let dy = u32::from(y0.saturating_sub(y)) + u32::from(y.saturating_sub(y1));
            if dx + dy < r {
                maybe.push(slot);
            }
        };
        match self.search {
            ProximitySearch::Linear => {
                for (slot, p) in self.probes.iter().enumerate() {
                    if p.live {
                        test(slot, p, &mut self.close, &mut self.maybe);
                    }
                }
            }
            ProximitySearch::Grid => {
                // Candidates into `close`, then tested in slot order (as the linear scan).
                let mut cand = core::mem::take(&mut self.close);
                self.grid.candidates(x, y, &self.probes, &mut cand);
                if cand.len() > 1 {
                    cand.sort_unstable();
                    cand.dedup();
                }
                for &slot in &cand {
                    test(
                        slot,
                        &self.probes[slot],
                        &mut self.scratch_close,
                        &mut self.maybe,
                    );
                }
                cand.clear();
                self.close = core::mem::replace(&mut self.scratch_close, cand);
            }
        }
        if !self.maybe.is_empty() {
            let maybe = core::mem::take(&mut self.maybe);
            let before = self.close.len();
            for &slot in &maybe {
                if self.members_close(slot, x, y) {
                    self.close.push(slot);
                }
            }
            if before > 0 && self.close.len() > before {
                self.close.sort_unstable();
            }
            self.maybe = maybe;
        }
        let member = Member {
            seq,
            x: e.x,
            y: e.y,
        };
        // 3. CreateNew, AddTo or MergeAndAdd.
        let slot = if self.close.is_empty() {
            let id = self.next_id;
            self.next_id = self.next_id.wrapping_add(1);
            let slot = match self.free.pop() {
                Some(s) => s,
                None => {
                    self.slots.push(Cluster::default());
                    self.probes.push(Probe::default());
                    self.slots.len() - 1
                }
            };
            let c = &mut self.slots[slot];
            c.id = id;
            c.born = e.t;
            c.live = true;
            c.sum_x = 0;
            c.sum_y = 0;
            c.members.clear();
            c.mavg = (fx, fy);
            c.hull = (e.x, e.y, e.x, e.y);
            c.cells = NO_CELLS;
            slot
        } else {
            let mut close = core::mem::take(&mut self.close);
            let target = *close
                .iter()
                .min_by_key(|&&s| (self.slots[s].born, self.slots[s].id))
                .unwrap_or(&close[0]);
            for &other in close.iter().filter(|&&s| s != target) {
                self.merge_into(target, other);
            }
            close.clear();
            self.close = close;
            let a = self.params.alpha;
            let c = &mut self.slots[target];
            c.mavg = (a * fx + (1.0 - a) * c.mavg.0, a * fy + (1.0 - a) * c.mavg.1);
            target
        };
        let c = &mut self.slots[slot];
        c.hull = (
            c.hull.0.min(e.x),
            c.hull.1.min(e.y),
            c.hull.2.max(e.x),
            c.hull.3.max(e.y),
        );
        c.members.push_back(member);
        c.sum_x += u64::from(e.x);
        c.sum_y += u64::from(e.y);
        c.last = e.t;
        self.probes[slot] = Probe {
            mavg: c.mavg,
            hull: c.hull,
            id: c.id,
            live: true,
        };
        if self.search == ProximitySearch::Grid {
            let cells = self.grid.range(c.hull, r);
            if cells != c.cells {
                let (old, id) = (c.cells, c.id);
                c.cells = cells;
                self.grid.register(slot, id, old, cells, &self.probes);
            }
        }
        self.buffer.push_back(Entry { seq, slot });
        self.oldest_t.push_back(e.t);
        slot
    }
}

/// Clustering as a filter stage (spec name `cluster`): keeps each event whose cluster, once the
/// event has joined it, holds at least `min_events` events.
#[derive(Clone, Debug)]
pub struct ClusterFilter {
    clusterer: Clusterer,
    min_events: usize,
    stats: StageStats,
}

impl ClusterFilter {
    /// The filter; fails if `params` are out of range.
    pub fn new(params: ClusterParams, min_events: usize) -> Result<Self, ParamError> {
        Ok(ClusterFilter {
            clusterer: Clusterer::new(params)?,
            min_events,
            stats: StageStats::default(),
        })
    }

    /// The clustering inside.
    pub fn clusterer(&self) -> &Clusterer {
        &self.clusterer
    }
}

impl Stage for ClusterFilter {
    type In = Event;
    type Out = Event;

    fn process(&mut self, input: &[Event], out: &mut Vec<Event>) {
        let before = out.len();
        for e in input {
            let slot = self.clusterer.add(e);
            if self.clusterer.slots[slot].len() >= self.min_events {
                out.push(*e);
            }
        }
        self.stats.count_filter(input.len(), out.len() - before);
    }

    fn stats(&self) -> StageStats {
        self.stats
    }

    fn name(&self) -> &str {
        "cluster"
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ev(t: i64, x: u16, y: u16) -> Event {
        Event::new(Timestamp(t), x, y, true)
    }

    fn clusterer(n: usize, r: u32) -> Clusterer {
        Clusterer::new(ClusterParams {
            buffer: n,
            radius: r,
            ..ClusterParams::default()
        })
        .unwrap()
    }

    #[test]
    fn near_events_share_a_cluster_far_ones_do_not() {
        let mut c = clusterer(100, 5);
        let a = c.add(&ev(0, 10, 10));
        assert_eq!(c.add(&ev(1, 12, 11)), a); // Manhattan 3 < 5
        let b = c.add(&ev(2, 40, 40));
        assert_ne!(a, b);
        assert_eq!(c.clusters().count(), 2);
        let ca = c.get(a).unwrap();
        assert_eq!(ca.len(), 2);
        assert_eq!(ca.centroid(), (11.0, 10.5));
        assert_eq!(ca.bbox(), (10, 10, 12, 11));
        // μ̂ = 0.7·(12, 11) + 0.3·(10, 10).
        let (mx, my) = ca.moving_average();
        assert!((mx - 11.4).abs() < 1e-12 && (my - 10.7).abs() < 1e-12);
    }

    /// A cluster of 150 events, 135 of them at x ∈ {0, 1} and a tail walking to x = 30 (so μ̂
    /// is far from the block); then an event at (0, 1), within r of the block only.
    fn block_and_tail(samples: usize, seed: u64) -> (Clusterer, usize, usize) {
        let mut c = Clusterer::new(ClusterParams {
            buffer: 200,
            radius: 3,
            samples,
            seed,
            ..ClusterParams::default()
        })
        .unwrap();
        let mut t = 0;
        let slot = c.add(&ev(t, 0, 0));
        for k in 1..135 {
            t += 1;
            assert_eq!(c.add(&ev(t, k % 2, 0)), slot);
        }
        // Steps of 2 px: each event is within r of μ̂, which lags by ≈ 0.9 px.
        for x in 1..=15 {
            t += 1;
            assert_eq!(c.add(&ev(t, 2 * x, 0)), slot);
        }
        assert_eq!(c.clusters().count(), 1);
        assert_eq!(c.get(slot).unwrap().len(), 150);
        assert!(c.get(slot).unwrap().moving_average().0 > 25.0);
        let joined = c.add(&ev(t + 1, 0, 1));
        (c, slot, joined)
    }

    #[test]
    fn with_more_members_than_kappa_proximity_samples_them() {
        // κ = 0: no member is looked at, μ̂ is far: a new cluster.
        let (c, slot, joined) = block_and_tail(0, 1);
        assert_ne!(joined, slot);
        assert_eq!(c.clusters().count(), 2);
        // κ = 5 of 150 members, 135 of them close: the draws find one (for every seed tried;
        // missing would take five draws among the 15 far ones, p = 0.1⁵).
        for seed in 1..20 {
            let (c, slot, joined) = block_and_tail(5, seed);
            assert_eq!(joined, slot, "seed {seed}");
            assert_eq!(c.clusters().count(), 1);
            assert_eq!(c.get(slot).unwrap().len(), 151);
        }
    }

    #[test]
    fn an_event_close_to_two_clusters_merges_them_into_the_oldest() {
        let mut c = clusterer(100, 4);
        let a = c.add(&ev(0, 10, 10));
        let b = c.add(&ev(1, 16, 10));
        assert_ne!(a, b);
        let id_a = c.get(a).unwrap().id();
        let m = c.add(&ev(2, 13, 10)); // 3 from both
        assert_eq!(m, a);
        assert_eq!(c.clusters().count(), 1);
        let merged = c.get(m).unwrap();
        assert_eq!((merged.id(), merged.len()), (id_a, 3));
        assert_eq!(merged.centroid(), (13.0, 10.0));
    }

    #[test]
    fn events_leave_their_cluster_with_the_buffer_and_empty_clusters_die() {
        let mut c = clusterer(3, 3);
        let a = c.add(&ev(0, 10, 10));
        c.add(&ev(1, 50, 50));
        c.add(&ev(2, 51, 50));
        assert_eq!(c.horizon(), Some(Timestamp(0)));
        c.add(&ev(3, 52, 50)); // evicts (10, 10): its cluster dies
        assert!(c.get(a).is_none() || c.get(a).unwrap().id() != 0);
        assert_eq!(c.clusters().count(), 1);
        assert_eq!(c.horizon(), Some(Timestamp(1)));
        let (_, only) = c.clusters().next().unwrap();
        assert_eq!(only.len(), 3);
    }

    #[test]
    fn the_moving_average_follows_a_contour_without_drifting_to_the_origin() {
        let mut c = clusterer(200, 6);
        let mut slot = 0;
        for k in 0..100 {
            slot = c.add(&ev(k, 100 + (k % 3) as u16, 80));
        }
        let (mx, my) = c.get(slot).unwrap().moving_average();
        assert!(
            (mx - 101.0).abs() < 1.5 && (my - 80.0).abs() < 1e-9,
            "({mx}, {my})"
        );
    }
}
