//! Attention Priority Map (APM): pass the events of regions that are busier than the rest of the
//! scene (paper 002, Rodríguez-Gómez et al., §IV-C, Eq. (1), Table 2).
//!
//! On a moving drone the static background fires too; moving objects fire *more*. The APM `Ω`
//! is a map at sensor resolution that counts, with a distance weighting, the events of the last
//! `n^A` events around each pixel; an event is passed on only where `Ω`, normalised to `[0, 1]`,
//! is at least `ω`. In the paper's pipeline (Algorithm 1, line 6) only the passed events reach
//! the (expensive) clustering.
//!
//! # Semantics, exactly
//!
//! - **Window (Eq. 1)**. An event at `(u, v)` adds `l − D((u, v), (i, j)) + 1` to every pixel
//!   `(i, j)` with `i ∈ [u − (l−1)/2, u + (l−1)/2]` and `j ∈ [v − (l−1)/2, v + (l−1)/2]`, `D`
//!   the Manhattan distance. The pixels are the integers in those real intervals, so the window
//!   is the square of half-width `r = ⌊(l − 1)/2⌋`: `l × l` for odd `l`, `(l − 1) × (l − 1)` for
//!   even `l` (an even-sized window cannot be centred on a pixel). Every weight is positive: from
//!   `l + 1` at the centre down to `l + 1 − 2r` (2 for odd `l`, 3 for even `l`) at the corners.
//! - **Sensor border**. `Ω` exists only on the sensor: the window of an event near the border is
//!   clipped, the pixels outside are not stored and take no part in the maximum. Removal clips
//!   identically, so what an event added is exactly what its removal subtracts.
//! - **Buffer `B^A`**. `Ω` is the sum of the windows of the last `n^A` events received (on the
//!   sensor). When an event arrives and `B^A` is full, the oldest event leaves `B^A` and its
//!   window is subtracted (the paper: "events that become old are removed from `B^A` and from Ω
//!   similarly as in Equation (1)"). The buffer counts events, not time: the paper's "variable
//!   time window" is the time the last `n^A` events span.
//! - **Order of update and test** (Algorithm 1 calls one `APMFiltered(e)`; §IV-C describes the
//!   update "with each incoming event" first and the test of "an incoming event" after, and `Ω`
//!   is "computed only with the last `n^A` events received", which include the incoming one):
//!   the oldest event is removed, the incoming event is added, then the incoming event is tested
//!   against the updated map. So an event's own window counts towards its own priority.
//! - **Normalisation**. "`Ω` is kept normalized within the range `[0, 1]`": normalised
//!   `Ω̂ = Ω / max Ω`, the maximum taken over the whole sensor at that moment (`Ω ≥ 0`
//!   everywhere and untouched pixels are 0, so this is also min–max normalisation whenever some
//!   pixel is 0). The event passes iff `Ω̂(u, v) ≥ ω`, evaluated without division as
//!   `Ω(u, v) ≥ ω · max Ω` in `f64` (both integers are exact in `f64`; the product is rounded
//!   once). Consequences: `ω = 0` passes everything, `ω = 1` passes only events at a current
//!   maximum, and the event at the hottest pixel always passes — `Ω` is relative, so a scene
//!   with no moving object still has a "most active" region.
//! - **Polarity and time** are ignored (the map counts events, Eq. 1 has no polarity). The
//!   stage does not look at timestamps at all, so unsorted input is processed as given.
//! - **Events outside the sensor** (which validated input does not contain) touch no state and
//!   are filtered; [`Apm::outside_sensor`] counts them.
//!
//! # Cost
//!
//! `Ω` holds integers, stored as `i16` (the largest possible value, `n^A · (l + 1) ≤ 500 · 41 =
//! 20 500`, fits, and signed 16-bit maxima are SIMD instructions on every x86-64) on a padded
//! grid: `⌊(l − 1)/2⌋` cells of padding on every side, so no window is ever clipped and a row
//! update is whole 8-lane chunks with no edge test. The padding cells start at `i16::MIN` and
//! stay in `i16::MIN ..= i16::MIN + 20 500 < 0`, below every sensor cell (`≥ 0`): they take no
//! part in any maximum without being masked out, and what an event added is exactly what its
//! removal subtracts on the sensor too. One event updates at most two windows — `O(l²)`, SSE2
//! row updates, one bounds check per window — and nothing else: no pass over the map (when the
//! leaving event is at the entering event's pixel the map does not change and neither window
//! is written). The decision needs `max Ω` only through `Ω(u, v) ≥ ω · max Ω`, an integer
//! compare against a precomputed threshold per value of the maximum, and the stage keeps just
//! enough to settle that test exactly:
//!
//! - an upper bound `hi` of `max Ω` (no cell exceeds it) and `at_hi`, the number of cells equal
//!   to `hi`, or 0 when that is not known. While `at_hi > 0`, `hi` *is* the maximum. The window
//!   updates keep both true at a few SIMD operations per row: the added window's largest cell
//!   raises `hi` (then the cells at the new `hi` are all in that window and are counted there)
//!   or ties it (its cells that reached `hi` are counted); a removed window whose cells were at
//!   `hi` is counted out of `at_hi`, and when none is left `hi` becomes `hi − 1` and only an
//!   upper bound;
//! - a lower bound: the largest cell of the window just added, and one remembered cell (the
//!   last maximum found, or the highest event pixel since).
//!
//! When `hi` is only an upper bound the test is still settled without the maximum whenever
//! `Ω(u, v) ≥ ω · hi` (pass) or `Ω(u, v) < ω · lower` (fail): `ω · m`, rounded once in `f64`, is
//! non-decreasing in `m`, so a bound on the right side gives the exact decision. Only an event
//! between the two makes the stage recompute the maximum, and that does not rescan the map
//! either: the map is cut into blocks of 8 × 8 cells, each with an upper bound of its maximum
//! (raised to the added window's largest cell by every add that touches the block; a
//! subtraction keeps it true), and each row of blocks with an upper bound of its blocks'. The
//! recomputation, given the lower bound, refreshes only the blocks whose bound reaches it
//! (raising the lower bound as it goes; a block below it cannot hold the maximum, and a row of
//! blocks below it is skipped whole), takes the largest bound — now exact for every block that
//! can hold the maximum — and counts the cells at it in the blocks that hold it. On the ECD
//! recordings this happens for ≈ 1–3 % of the events ([`Apm::rescans`] counts it).
//! [`Stage::process`] settles the maximum at the end of every packet, so [`Apm::max_omega`]
//! and [`Apm::priority`] are exact and O(1) after it; after a direct [`Apm::attend`] they stay
//! exact (a pass over the map if only bounds are kept; [`Apm::settle`] pays it once). Nothing
//! is allocated per event. The SSE2 lane operations have a portable scalar twin, used on other
//! targets and checked equal to them in the tests.
//!
//! `tests/filter_apm.rs` checks the decisions and the maximum after every event against a
//! recomputation of `Ω` from scratch, and against an incremental map that scans the whole map
//! for its maximum; the unit tests check the bounds, the counts, the block and row bounds and
//! the padding against the map after every event (proptest), on streams that keep moving, tying
//! and losing the maximum.
//!
//! # Parameters (Table 2)
//!
//! The paper tunes `ω`, `l`, `n^A` per scenario by simulated annealing (§V) and publishes only
//! their search spaces, which this stage enforces as the valid ranges: `l ∈ [5, 40]`,
//! `n^A ∈ [50, 500]`, `ω ∈ [0, 1]`. It publishes no trained values; the defaults here are `l = 7`,
//! `n^A = 250` (middle of its range) and `ω = 0.5` (middle of its range).

use alloc::vec;
use alloc::vec::Vec;

use crate::event::{Event, SensorSize};
use crate::params::ParamError;
use crate::stage::{Stage, StageStats};

/// Smallest window size `l` (Table 2).
pub const L_MIN: u16 = 5;
/// Largest window size `l` (Table 2).
pub const L_MAX: u16 = 40;
/// Smallest buffer size `n^A` (Table 2).
pub const N_A_MIN: u32 = 50;
/// Largest buffer size `n^A` (Table 2).
pub const N_A_MAX: u32 = 500;
/// Parameters of [`Apm`] (paper 002, Table 2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ApmParams {
    /// Window size `l` in pixels (spec name `l`), `5 ≤ l ≤ 40`; the window is the square of
    /// half-width `⌊(l − 1)/2⌋` (see the [module docs](self)). Default 7.
    pub l: u16,
    /// Buffer size `n^A`: how many of the latest events make up `Ω` (spec name `n_a`),
    /// `50 ≤ n^A ≤ 500`. Default 250.
    pub n_a: u32,
    /// Threshold `ω` on the normalised map (spec name `omega`), `0 ≤ ω ≤ 1`. Default 0.5.
    pub omega: f64,
}

impl Default for ApmParams {
    fn default() -> Self {
        ApmParams {
            l: 7,
            n_a: 250,
            omega: 0.5,
        }
    }
}

impl ApmParams {
    /// Checks the ranges documented on each field (Table 2's search spaces).
    pub fn validate(&self) -> Result<(), ParamError> {
        if !(L_MIN..=L_MAX).contains(&self.l) {
            return Err(ParamError::new("apm", "l", self.l, "5 ..= 40"));
        }
        if !(N_A_MIN..=N_A_MAX).contains(&self.n_a) {
            return Err(ParamError::new("apm", "n_a", self.n_a, "50 ..= 500"));
        }
        if !(0.0..=1.0).contains(&self.omega) {
            return Err(ParamError::new("apm", "omega", self.omega, "0 ..= 1"));
        }
        Ok(())
    }

    /// Half-width of the window, `⌊(l − 1)/2⌋`.
    pub const fn radius(&self) -> u16 {
        (self.l - 1) / 2
    }

    /// The weight Eq. (1) adds at Manhattan distance `d` from the event (`l − d + 1`).
    pub const fn weight(&self, d: u16) -> u16 {
        self.l + 1 - d
    }

    /// The largest value `Ω` can reach: every buffered event at one pixel, `n^A · (l + 1)`.
    pub const fn max_possible(&self) -> u32 {
        self.n_a * (self.l as u32 + 1)
    }
}

/// The Attention Priority Map stage (spec name `apm`). See the [module docs](self).
#[derive(Clone, Debug)]
pub struct Apm {
    params: ApmParams,
    sensor: SensorSize,
    width: usize,
    height: usize,
    /// Half-width of the window.
    r: usize,
    /// Side of the window, `2r + 1`.
    side: usize,
    /// 8-lane chunks per window row, `⌈side / 8⌉`.
    chunks: usize,
    /// Eq. (1) weights of the full window, row-major, `side` rows of `8 · chunks` values: the
    /// `side` weights, then zeros (a row is added in whole 8-lane chunks).
    kernel: Vec<i16>,
    /// Row length of `map` (a multiple of [`BLOCK`]).
    stride: usize,
    /// `Ω` on a padded grid, row-major, `stride` columns: sensor pixel `(x, y)` is cell
    /// `(y + r) · stride + x + r`, so the window of any event lies inside the grid and is never
    /// clipped. Sensor cells hold `0 ..= max_possible`; every other cell started at [`PAD`] and
    /// holds `PAD ..= PAD + max_possible`, which is negative: padding never reaches the maximum.
    map: Vec<i16>,
    /// `thr[m]`: the smallest integer `v` with `v ≥ ω · m` in `f64`, for `m ∈ 0 ..= max_possible`;
    /// so `Ω(u, v) ≥ ω · m ⇔ Ω(u, v) ≥ thr[m]`, and `thr` is non-decreasing.
    thr: Vec<i16>,
    /// Upper bound of `max Ω`: no cell exceeds it. Equal to `max Ω` whenever `at_hi > 0`.
    hi: i16,
    /// The number of cells equal to `hi`, or 0 when it is not known (then `hi` is only an
    /// upper bound: `max Ω ≤ hi`).
    at_hi: u32,
    /// Index of a sensor cell of `map`: `map[witness]` is a lower bound of `max Ω`.
    witness: usize,
    /// Per block of [`BLOCK`]` × `[`BLOCK`] cells of `map`: an upper bound of the block's
    /// maximum. Row-major, `block_stride` per row of blocks (the `stride / BLOCK` blocks, then
    /// [`PAD`] up to whole 8-lane chunks).
    block_ub: Vec<i16>,
    /// Per row of blocks: an upper bound of its `block_ub` values (then [`PAD`] up to whole
    /// 8-lane chunks).
    row_ub: Vec<i16>,
    /// Row length of `block_ub`, `stride / BLOCK` rounded up to a multiple of 8.
    block_stride: usize,
    /// How many times the maximum was recomputed (from the block maxima).
    rescans: u64,
    /// `B^A`: coordinates of the buffered events, a ring of capacity `n^A`.
    ring: Vec<(u16, u16)>,
    /// Next slot of `ring` to write (the oldest event once the ring is full).
    head: usize,
    stats: StageStats,
    outside_sensor: u64,
}

/// Initial value of the padding cells of the map: `PAD + max_possible ≤ −32 768 + 20 500 < 0`,
/// so a padding cell never exceeds a sensor cell (all ≥ 0) and never overflows.
const PAD: i16 = i16::MIN;

/// Side of the square blocks whose maxima the recomputation of the maximum keeps (one 8-lane
/// chunk wide).
const BLOCK: usize = 8;

impl Apm {
    /// An APM for events from `sensor`; fails if `params` are out of range.
    pub fn new(sensor: SensorSize, params: ApmParams) -> Result<Self, ParamError> {
        params.validate()?;
        let r = usize::from(params.radius());
        let side = 2 * r + 1;
        let chunks = side.div_ceil(8);
        let lanes = 8 * chunks;
        let mut kernel = vec![0i16; side * lanes];
        for dy in 0..side {
            for dx in 0..side {
                let d = dy.abs_diff(r) + dx.abs_diff(r);
                // d ≤ 2r ≤ l − 1, so the weight is at least 2.
                kernel[dy * lanes + dx] = params.weight(d as u16) as i16;
            }
        }
        let (width, height) = (usize::from(sensor.width()), usize::from(sensor.height()));
        // Columns: r padding, the sensor, r padding, and the zero-weight lanes of the last chunk.
        let stride = (width + 2 * r + lanes - side).div_ceil(BLOCK) * BLOCK;
        let rows = (height + 2 * r).div_ceil(BLOCK) * BLOCK;
        let block_stride = (stride / BLOCK).div_ceil(8) * 8;
        let block_rows = rows / BLOCK;
        let omega = params.omega;
        // ω ≤ 1, so ω · m ≤ m (rounding is monotone): every threshold fits.
        let thr = (0..=params.max_possible())
            .map(|m| {
                let p = omega * f64::from(m);
                // The smallest integer ≥ p (0 ≤ p ≤ m ≤ i16::MAX, truncation is exact).
                let t = p as i16;
                t + i16::from(f64::from(t) < p)
            })
            .collect();
        let mut apm = Apm {
            params,
            sensor,
            width,
            height,
            r,
            side,
            chunks,
            kernel,
            stride,
            map: vec![PAD; stride * rows],
            thr,
            hi: 0,
            at_hi: 0,
            witness: 0,
            block_ub: vec![PAD; block_rows * block_stride],
            row_ub: vec![PAD; block_rows.div_ceil(8) * 8],
            block_stride,
            rescans: 0,
            ring: Vec::with_capacity(params.n_a as usize),
            head: 0,
            stats: StageStats::default(),
            outside_sensor: 0,
        };
        apm.reset();
        Ok(apm)
    }

    /// Map index of sensor pixel `(x, y)`.
    #[inline(always)]
    fn cell(&self, x: usize, y: usize) -> usize {
        (y + self.r) * self.stride + x + self.r
    }

    /// Empties the buffer and the map (all zero) and forgets the counts.
    pub fn reset(&mut self) {
        self.map.fill(PAD);
        for y in 0..self.height {
            let c = self.cell(0, y);
            self.map[c..c + self.width].fill(0);
        }
        self.hi = 0;
        self.at_hi = 0;
        self.witness = self.cell(0, 0);
        self.rescans = 0;
        self.block_ub.fill(PAD);
        self.row_ub.fill(PAD);
        for by in 0..self.map.len() / self.stride / BLOCK {
            for bx in 0..self.stride / BLOCK {
                let m = lanes::block_max(&self.map[self.block_start(by, bx)..], self.stride);
                self.block_ub[by * self.block_stride + bx] = m;
                self.row_ub[by] = self.row_ub[by].max(m);
            }
        }
        self.ring.clear();
        self.head = 0;
        self.stats = StageStats::default();
        self.outside_sensor = 0;
    }

    /// Map index of the first cell of block `bx` of block row `by`.
    #[inline(always)]
    fn block_start(&self, by: usize, bx: usize) -> usize {
        by * BLOCK * self.stride + bx * BLOCK
    }

    /// The parameters in use.
    pub fn params(&self) -> ApmParams {
        self.params
    }

    /// The sensor the map was built for.
    pub fn sensor(&self) -> SensorSize {
        self.sensor
    }

    /// Events seen outside the sensor (filtered without touching the map).
    pub fn outside_sensor(&self) -> u64 {
        self.outside_sensor
    }

    /// How many times `max Ω` had to be recomputed (from the block maxima) because a decision
    /// needed it and the bounds kept per event did not settle it (see the
    /// [module docs](self#cost)); for measurement.
    pub fn rescans(&self) -> u64 {
        self.rescans
    }

    /// `Ω(x, y)`, the integer sum of Eq. (1) weights (0 off the sensor).
    pub fn omega(&self, x: u16, y: u16) -> u32 {
        if !self.sensor.contains(x, y) {
            return 0;
        }
        self.map[self.cell(usize::from(x), usize::from(y))] as u32
    }

    /// `Ω` over the whole sensor, row-major, `width × height` (a copy, for inspection).
    pub fn omega_map(&self) -> Vec<u32> {
        (0..self.height)
            .flat_map(|y| {
                let c = self.cell(0, y);
                &self.map[c..c + self.width]
            })
            .map(|&v| v as u32)
            .collect()
    }

    /// `max Ω` over the sensor (0 while the buffer is empty), exact. O(1) after
    /// [`Stage::process`]; after a direct [`Apm::attend`] that left only bounds of the maximum
    /// it is found by a pass over the map (call [`Apm::settle`] first to pay that once).
    pub fn max_omega(&self) -> u32 {
        if self.at_hi > 0 || self.hi == 0 {
            self.hi as u32
        } else {
            // Padding cells are negative and the sensor cells ≥ 0.
            lanes::max_of(&self.map) as u32
        }
    }

    /// Makes `max Ω` known exactly (from the block maxima if only bounds of it are kept), so
    /// that [`Apm::max_omega`] and [`Apm::priority`] are O(1). [`Stage::process`] does this at
    /// the end of every packet.
    pub fn settle(&mut self) {
        if self.at_hi == 0 && self.hi > 0 {
            self.rescan(self.map[self.witness]);
        }
    }

    /// Normalised priority `Ω(x, y) / max Ω` in `[0, 1]` (0 while the map is empty or off the
    /// sensor).
    pub fn priority(&self, x: u16, y: u16) -> f64 {
        let max = self.max_omega();
        if max == 0 {
            return 0.0;
        }
        f64::from(self.omega(x, y)) / f64::from(max)
    }

    /// The events of `B^A`, oldest first, as pixel coordinates.
    pub fn buffered(&self) -> impl Iterator<Item = (u16, u16)> + '_ {
        // While the ring fills, `head == len` and `older` is empty; once full, `head` is the
        // oldest slot.
        let (newer, older) = self.ring.split_at(self.head);
        older.iter().chain(newer).copied()
    }

    /// Number of events in `B^A` (at most `n^A`).
    pub fn buffered_len(&self) -> usize {
        self.ring.len()
    }

    /// Raises the upper bounds of the blocks of the window just added for the event at
    /// `(x, y)` to `largest`, the window's largest cell (a subtraction keeps every bound true).
    #[inline(always)]
    fn raise(&mut self, x: usize, y: usize, largest: i16) {
        // The window's top-left cell is `(y, x)` of the padded grid.
        let last = self.side - 1;
        let (bx0, bx1) = (x / BLOCK, (x + last) / BLOCK);
        let (by0, by1) = (y / BLOCK, (y + last) / BLOCK);
        for by in by0..=by1 {
            let row = by * self.block_stride;
            for ub in &mut self.block_ub[row + bx0..=row + bx1] {
                *ub = (*ub).max(largest);
            }
            self.row_ub[by] = self.row_ub[by].max(largest);
        }
    }

    /// Subtracts the window of the event leaving `B^A` (sensor pixel `(x, y)`), keeping `hi` /
    /// `at_hi` true.
    #[inline(always)]
    fn remove(&mut self, x: usize, y: usize) {
        let m = y * self.stride + x;
        let (stride, side, chunks) = (self.stride, self.side, self.chunks);
        let map = &mut self.map[m..];
        if self.at_hi == 0 {
            // Only an upper bound is kept: subtracting cannot break it.
            sub_window::<false>(map, stride, &self.kernel, side, chunks, 0);
            return;
        }
        if sub_window::<true>(map, stride, &self.kernel, side, chunks, self.hi) {
            // Some cell of the chunks was at `hi` before: count the window's cells that were
            // (their value is now `hi − w`, `w > 0` their weight).
            let left = count_window(
                map,
                stride,
                &self.kernel,
                side,
                chunks,
                self.hi,
                Count::WasBeforeSub,
            );
            self.at_hi -= left;
            if self.at_hi == 0 {
                // No cell is at `hi` any more and none rose: the maximum is below it.
                self.hi -= 1;
            }
        }
    }

    /// Adds the window of the incoming event (sensor pixel `(x, y)`), keeping `hi` / `at_hi`
    /// and the block bounds true. Returns the largest value of the chunks it updated (a cell
    /// value: a lower bound of `max Ω`).
    #[inline(always)]
    fn add(&mut self, x: usize, y: usize) -> i16 {
        let m = y * self.stride + x;
        let (stride, side, chunks) = (self.stride, self.side, self.chunks);
        let largest = add_window(&mut self.map[m..], stride, &self.kernel, side, chunks);
        self.raise(x, y, largest);
        let map = &self.map[m..];
        if largest > self.hi {
            // A new maximum: every other cell is at most the old `hi`, so the cells at
            // `largest` are in this window.
            self.hi = largest;
            self.at_hi = count_window(map, stride, &self.kernel, side, chunks, largest, Count::All);
        } else if largest == self.hi && self.at_hi > 0 {
            // Cells of the window that reached `hi` (those already there before would now
            // exceed it, so every window cell at `hi` is new).
            self.at_hi += count_window(
                map,
                stride,
                &self.kernel,
                side,
                chunks,
                largest,
                Count::InWindow,
            );
        }
        largest
    }

    /// Recomputes `max Ω` and the number of cells at it, given `lower ≤ max Ω`: refreshes the
    /// maxima of the blocks whose upper bound reaches the running lower bound (a block below it
    /// cannot hold the maximum; rows of blocks whose bound is below it are skipped whole), takes
    /// the largest block maximum and counts the cells at it in the blocks that hold it.
    #[cold]
    #[inline(never)]
    fn rescan(&mut self, lower: i16) {
        self.rescans += 1;
        let mut lower = lower.max(0);
        let bs = self.block_stride;
        for rows in 0..self.row_ub.len() / 8 {
            let mut candidates = lanes::ge_mask(&self.row_ub[8 * rows..], lower);
            while candidates != 0 {
                let by = 8 * rows + candidates.trailing_zeros() as usize;
                candidates &= candidates - 1;
                if self.row_ub[by] < lower {
                    continue;
                }
                let mut row_max = PAD;
                for chunk in 0..bs / 8 {
                    let at = by * bs + 8 * chunk;
                    // The bounds below `lower` stay as they are: take their maximum now, and
                    // the others' one by one (no vector reload of values just stored).
                    let (mut mask, below) = lanes::split_at(&self.block_ub[at..], lower);
                    row_max = row_max.max(below);
                    while mask != 0 {
                        let b = at + mask.trailing_zeros() as usize;
                        mask &= mask - 1;
                        if self.block_ub[b] >= lower {
                            let start = self.block_start(by, b - by * bs);
                            let m = lanes::block_max(&self.map[start..], self.stride);
                            self.block_ub[b] = m;
                            lower = lower.max(m);
                        }
                        row_max = row_max.max(self.block_ub[b]);
                    }
                }
                self.row_ub[by] = row_max;
            }
        }
        // Every block that can hold the maximum is exact now; the others' bounds are below it.
        let max = lanes::max_of(&self.row_ub);
        self.hi = max;
        if max == 0 {
            self.at_hi = 0;
            return;
        }
        let (mut count, mut first) = (0, usize::MAX);
        for (by, _) in self.row_ub.iter().enumerate().filter(|&(_, &m)| m == max) {
            for chunk in 0..bs / 8 {
                let mut mask = lanes::eq_mask(&self.block_ub[by * bs + 8 * chunk..], max);
                while mask != 0 {
                    let bx = 8 * chunk + mask.trailing_zeros() as usize;
                    mask &= mask - 1;
                    let start = self.block_start(by, bx);
                    let (n, at) = lanes::block_count(&self.map[start..], self.stride, max);
                    count += n;
                    if first == usize::MAX {
                        first = start + at;
                    }
                }
            }
        }
        self.at_hi = count;
        self.witness = first;
    }

    /// Adds `e` to the map (removing the oldest event if `B^A` is full) and tells whether it
    /// attracts attention (`Ω(u, v) ≥ ω · max Ω` after the update). Events off the sensor touch
    /// nothing, are counted by [`Apm::outside_sensor`] and do not pass. For callers that host the
    /// map inside another stage; [`Stage::process`] calls this and also keeps the stats.
    #[inline(always)]
    pub fn attend(&mut self, e: &Event) -> bool {
        if e.x >= self.sensor.width() || e.y >= self.sensor.height() {
            self.outside_sensor += 1;
            return false;
        }
        let (x, y) = (usize::from(e.x), usize::from(e.y));
        let at = self.cell(x, y);
        let cap = self.params.n_a as usize;
        let largest = if self.ring.len() == cap {
            let old = core::mem::replace(&mut self.ring[self.head], (e.x, e.y));
            if old == (e.x, e.y) {
                // The leaving window equals the entering one: the map does not change.
                self.map[at]
            } else {
                self.remove(usize::from(old.0), usize::from(old.1));
                self.add(x, y)
            }
        } else {
            self.ring.push((e.x, e.y));
            self.add(x, y)
        };
        self.head = if self.head + 1 == cap {
            0
        } else {
            self.head + 1
        };
        let own = self.map[at];
        if own > self.map[self.witness] {
            self.witness = at;
        }
        // `thr` is non-decreasing, so a bound of `max Ω` on the right side settles the test
        // whenever it settles it for the bound.
        if own >= self.thr[self.hi as usize] {
            // `Ω(u, v) ≥ ω · hi ≥ ω · max Ω`.
            return true;
        }
        if self.at_hi > 0 {
            // `hi` is the maximum.
            return false;
        }
        let lower = largest.max(self.map[self.witness]);
        if lower == self.hi || own < self.thr[lower as usize] {
            // `lower = max Ω`, or `Ω(u, v) < ω · lower ≤ ω · max Ω`.
            return false;
        }
        self.rescan(lower);
        own >= self.thr[self.hi as usize]
    }
}

/// What [`count_window`] counts.
#[derive(Clone, Copy, PartialEq, Debug)]
enum Count {
    /// Cells of the chunks equal to the value.
    All,
    /// Window cells (weight > 0) equal to the value.
    InWindow,
    /// Window cells that were equal to the value before their weight was subtracted.
    WasBeforeSub,
}

/// Subtracts the `side` kernel rows (`8 · chunks` weights each, contiguous) from the map rows
/// starting at `map[0]`, `stride` apart, in 8-lane chunks. With `TRACK`, tells whether any
/// updated cell was equal to `hi` before (a superset test: zero-weight lanes count too).
#[inline(always)]
fn sub_window<const TRACK: bool>(
    map: &mut [i16],
    stride: usize,
    kernel: &[i16],
    side: usize,
    chunks: usize,
    hi: i16,
) -> bool {
    match chunks {
        1 => sub_chunks::<1, TRACK>(map, stride, kernel, side, hi),
        2 => sub_chunks::<2, TRACK>(map, stride, kernel, side, hi),
        3 => sub_chunks::<3, TRACK>(map, stride, kernel, side, hi),
        4 => sub_chunks::<4, TRACK>(map, stride, kernel, side, hi),
        _ => sub_chunks::<5, TRACK>(map, stride, kernel, side, hi),
    }
}

/// Adds the kernel to the map (layout as [`sub_window`]). Returns the largest updated cell
/// (zero-weight lanes included).
#[inline(always)]
fn add_window(map: &mut [i16], stride: usize, kernel: &[i16], side: usize, chunks: usize) -> i16 {
    match chunks {
        1 => add_chunks::<1>(map, stride, kernel, side),
        2 => add_chunks::<2>(map, stride, kernel, side),
        3 => add_chunks::<3>(map, stride, kernel, side),
        4 => add_chunks::<4>(map, stride, kernel, side),
        _ => add_chunks::<5>(map, stride, kernel, side),
    }
}

/// [`sub_window`] for rows of `N` chunks (`l ≤ 40` needs at most 5).
#[inline(always)]
fn sub_chunks<const N: usize, const TRACK: bool>(
    map: &mut [i16],
    stride: usize,
    kernel: &[i16],
    side: usize,
    hi: i16,
) -> bool {
    let mut seen = lanes::Flag::default();
    // One bounds check for the whole window (the last row ends at `(side − 1) · stride + 8N`).
    let (c, w) = (
        map[..(side - 1) * stride + 8 * N].as_mut_ptr(),
        kernel[..side * 8 * N].as_ptr(),
    );
    for row in 0..side {
        for j in 0..N {
            // SAFETY: `row · stride + 8j + 8 ≤ (side − 1) · stride + 8N` and
            // `row · 8N + 8j + 8 ≤ side · 8N`: 8 cells of the map slice (borrowed mutably) and 8
            // weights of the kernel slice checked above. The values never leave their range: a
            // subtracted window was added when its event arrived.
            unsafe {
                lanes::sub_raw::<TRACK>(
                    c.add(row * stride + 8 * j),
                    w.add(row * 8 * N + 8 * j),
                    hi,
                    &mut seen,
                )
            };
        }
    }
    TRACK && seen.any()
}

/// [`add_window`] for rows of `N` chunks.
#[inline(always)]
fn add_chunks<const N: usize>(map: &mut [i16], stride: usize, kernel: &[i16], side: usize) -> i16 {
    let mut acc = lanes::Max::default();
    // One bounds check for the whole window, as in `sub_chunks`.
    let (c, w) = (
        map[..(side - 1) * stride + 8 * N].as_mut_ptr(),
        kernel[..side * 8 * N].as_ptr(),
    );
    for row in 0..side {
        for j in 0..N {
            // SAFETY: as in `sub_chunks`: 8 cells of the checked map slice and 8 weights of the
            // checked kernel slice. No overflow: see `PAD` and `ApmParams::max_possible`.
            unsafe {
                lanes::add_raw(
                    c.add(row * stride + 8 * j),
                    w.add(row * 8 * N + 8 * j),
                    &mut acc,
                )
            };
        }
    }
    acc.reduce()
}

/// Counts cells of the window's chunks (layout as [`sub_window`]) as `what` says, against
/// `value`.
#[cold]
#[inline(never)]
fn count_window(
    map: &[i16],
    stride: usize,
    kernel: &[i16],
    side: usize,
    chunks: usize,
    value: i16,
    what: Count,
) -> u32 {
    let mut n = 0;
    for (row, w) in kernel.chunks_exact(8 * chunks).take(side).enumerate() {
        let c = &map[row * stride..][..8 * chunks];
        for j in 0..chunks {
            n += lanes::count(&c[8 * j..], &w[8 * j..], value, what);
        }
    }
    n
}

/// The 8-lane operations of the map, in SSE2 (part of the x86-64 baseline, so present on every
/// x86-64 target); plain loops elsewhere (`tests`: both give the same results, see
/// `lanes_match_plain_loops`).
#[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
mod lanes {
    use super::Count;
    use core::arch::x86_64::{
        __m128i, _mm_add_epi16, _mm_and_si128, _mm_andnot_si128, _mm_cmpeq_epi16, _mm_cmpgt_epi16,
        _mm_cmplt_epi16, _mm_cvtsi128_si32, _mm_loadu_si128, _mm_max_epi16, _mm_movemask_epi8,
        _mm_or_si128, _mm_packs_epi16, _mm_set1_epi16, _mm_setzero_si128, _mm_shuffle_epi32,
        _mm_srli_epi32, _mm_storeu_si128, _mm_sub_epi16,
    };

    /// An 8-lane "some lane was equal" accumulator.
    #[derive(Clone, Copy)]
    pub(super) struct Flag(__m128i);

    impl Default for Flag {
        fn default() -> Self {
            // SAFETY: SSE2 is enabled (the module's cfg).
            Flag(unsafe { _mm_setzero_si128() })
        }
    }

    impl Flag {
        /// Whether any lane was set.
        #[inline(always)]
        pub(super) fn any(self) -> bool {
            // SAFETY: SSE2 is enabled (the module's cfg).
            unsafe { _mm_movemask_epi8(self.0) != 0 }
        }
    }

    /// An 8-lane running maximum (starting at 0).
    #[derive(Clone, Copy)]
    pub(super) struct Max(__m128i);

    impl Default for Max {
        fn default() -> Self {
            // SAFETY: SSE2 is enabled (the module's cfg).
            Max(unsafe { _mm_setzero_si128() })
        }
    }

    impl Max {
        /// The largest lane.
        #[inline(always)]
        pub(super) fn reduce(self) -> i16 {
            // SAFETY: SSE2 is enabled (the module's cfg); register-only operations.
            unsafe { hmax(self.0) }
        }
    }

    /// The largest of the 8 lanes.
    #[inline(always)]
    unsafe fn hmax(m: __m128i) -> i16 {
        // SAFETY: SSE2 is enabled (the module's cfg); register-only operations.
        unsafe {
            let m = _mm_max_epi16(m, _mm_shuffle_epi32::<0b01_00_11_10>(m));
            let m = _mm_max_epi16(m, _mm_shuffle_epi32::<0b10_11_00_01>(m));
            let m = _mm_max_epi16(m, _mm_srli_epi32::<16>(m));
            _mm_cvtsi128_si32(m) as i16
        }
    }

    /// The first 8 lanes of `c` (8 `i16`, checked by the slice index).
    #[inline(always)]
    fn load(c: &[i16]) -> __m128i {
        let c = &c[..8];
        // SAFETY: SSE2 is enabled (the module's cfg); `c` is 8 `i16` = 16 readable bytes, and
        // the unaligned load has no alignment requirement.
        unsafe { _mm_loadu_si128(c.as_ptr().cast()) }
    }

    /// One bit per lane (bit `i` for lane `i`) of a lane-wise comparison result.
    #[inline(always)]
    fn lane_bits(m: __m128i) -> u32 {
        // SAFETY: SSE2 is enabled (the module's cfg); register-only operations. Comparison
        // lanes are 0 or −1, which `packs` keeps as bytes 0 / −1.
        unsafe { _mm_movemask_epi8(_mm_packs_epi16(m, _mm_setzero_si128())) as u32 }
    }

    /// `c[i] −= w[i]` for the first 8 lanes; with `TRACK`, flags lanes where `c[i]` was `hi`.
    #[cfg(test)]
    pub(super) fn sub<const TRACK: bool>(c: &mut [i16], w: &[i16], hi: i16, seen: &mut Flag) {
        let (c, w) = (&mut c[..8], &w[..8]);
        // SAFETY: 8 writable cells (borrowed mutably) and 8 readable weights.
        unsafe { sub_raw::<TRACK>(c.as_mut_ptr(), w.as_ptr(), hi, seen) }
    }

    /// [`sub`] on pointers.
    ///
    /// # Safety
    /// `c` must be valid for reads and writes of 8 `i16`, `w` for reads of 8 `i16`.
    #[inline(always)]
    pub(super) unsafe fn sub_raw<const TRACK: bool>(
        c: *mut i16,
        w: *const i16,
        hi: i16,
        seen: &mut Flag,
    ) {
        // SAFETY: SSE2 is enabled (the module's cfg); 16 bytes at `c` (read, written) and at
        // `w` (read) by the caller's contract; unaligned loads and stores need no alignment.
        unsafe {
            let a = _mm_loadu_si128(c.cast());
            let b = _mm_loadu_si128(w.cast());
            if TRACK {
                seen.0 = _mm_or_si128(seen.0, _mm_cmpeq_epi16(a, _mm_set1_epi16(hi)));
            }
            _mm_storeu_si128(c.cast(), _mm_sub_epi16(a, b));
        }
    }

    /// `c[i] += w[i]` for the first 8 lanes, folding the results into `acc`.
    #[cfg(test)]
    pub(super) fn add(c: &mut [i16], w: &[i16], acc: &mut Max) {
        let (c, w) = (&mut c[..8], &w[..8]);
        // SAFETY: 8 writable cells (borrowed mutably) and 8 readable weights.
        unsafe { add_raw(c.as_mut_ptr(), w.as_ptr(), acc) }
    }

    /// [`add`] on pointers.
    ///
    /// # Safety
    /// As [`sub_raw`].
    #[inline(always)]
    pub(super) unsafe fn add_raw(c: *mut i16, w: *const i16, acc: &mut Max) {
        // SAFETY: as in `sub_raw`.
        unsafe {
            let v = _mm_add_epi16(_mm_loadu_si128(c.cast()), _mm_loadu_si128(w.cast()));
            acc.0 = _mm_max_epi16(acc.0, v);
            _mm_storeu_si128(c.cast(), v);
        }
    }

    /// How many of the first 8 lanes match `value` as `what` says (`w` the weights).
    #[inline(always)]
    pub(super) fn count(c: &[i16], w: &[i16], value: i16, what: Count) -> u32 {
        let (a, b) = (load(c), load(w));
        // SAFETY: SSE2 is enabled (the module's cfg); register-only operations.
        let eq = unsafe {
            let v = _mm_set1_epi16(value);
            let window = _mm_cmpgt_epi16(b, _mm_setzero_si128());
            match what {
                Count::All => _mm_cmpeq_epi16(a, v),
                Count::InWindow => _mm_and_si128(_mm_cmpeq_epi16(a, v), window),
                Count::WasBeforeSub => {
                    _mm_and_si128(_mm_cmpeq_epi16(_mm_add_epi16(a, b), v), window)
                }
            }
        };
        lane_bits(eq).count_ones()
    }

    /// Lanes (bit `i` for lane `i`) of the first 8 of `c` that are `≥ v`.
    #[inline(always)]
    pub(super) fn ge_mask(c: &[i16], v: i16) -> u32 {
        // SAFETY: SSE2 is enabled (the module's cfg); register-only operations.
        !lane_bits(unsafe { _mm_cmplt_epi16(load(c), _mm_set1_epi16(v)) }) & 0xff
    }

    /// Lanes (bits) of the first 8 of `c` that are `≥ v`, and the largest of the other lanes
    /// ([`PAD`](super::PAD) if none).
    #[inline(always)]
    pub(super) fn split_at(c: &[i16], v: i16) -> (u32, i16) {
        let a = load(c);
        // SAFETY: SSE2 is enabled (the module's cfg); register-only operations.
        unsafe {
            let below = _mm_cmplt_epi16(a, _mm_set1_epi16(v));
            let kept = _mm_or_si128(
                _mm_and_si128(below, a),
                _mm_andnot_si128(below, _mm_set1_epi16(super::PAD)),
            );
            (!lane_bits(below) & 0xff, hmax(kept))
        }
    }

    /// Lanes of the first 8 of `c` equal to `v`.
    #[inline(always)]
    pub(super) fn eq_mask(c: &[i16], v: i16) -> u32 {
        // SAFETY: SSE2 is enabled (the module's cfg); register-only operations.
        lane_bits(unsafe { _mm_cmpeq_epi16(load(c), _mm_set1_epi16(v)) })
    }

    /// The largest of the first 8 cells of 8 rows `stride` apart from `map[0]` (at least 0...
    /// unless every cell is negative: then the largest cell).
    #[inline(always)]
    pub(super) fn block_max(map: &[i16], stride: usize) -> i16 {
        let mut acc = load(map);
        for row in 1..8 {
            // SAFETY: SSE2 is enabled (the module's cfg); register-only operations.
            acc = unsafe { _mm_max_epi16(acc, load(&map[row * stride..])) };
        }
        // SAFETY: as above.
        unsafe { hmax(acc) }
    }

    /// The number of cells equal to `v` among the first 8 of 8 rows `stride` apart from
    /// `map[0]`, and the offset of the first of them (0 if none).
    #[inline(always)]
    pub(super) fn block_count(map: &[i16], stride: usize, v: i16) -> (u32, usize) {
        let (mut n, mut first) = (0, None);
        for row in 0..8 {
            let bits = eq_mask(&map[row * stride..], v);
            n += bits.count_ones();
            if bits != 0 && first.is_none() {
                first = Some(row * stride + bits.trailing_zeros() as usize);
            }
        }
        (n, first.unwrap_or(0))
    }

    /// The largest value of `map`, or 0 if larger (the map's sensor cells are ≥ 0).
    pub(super) fn max_of(map: &[i16]) -> i16 {
        let mut acc = [Max::default(); 4];
        let mut blocks = map.chunks_exact(32);
        for b in &mut blocks {
            for (a, c) in acc.iter_mut().zip(b.chunks_exact(8)) {
                // SAFETY: SSE2 is enabled (the module's cfg); register-only operations.
                a.0 = unsafe { _mm_max_epi16(a.0, load(c)) };
            }
        }
        let tail = blocks.remainder().iter().copied().fold(0, i16::max);
        acc.iter().map(|a| a.reduce()).fold(tail, i16::max)
    }
}

#[cfg(not(all(target_arch = "x86_64", target_feature = "sse2")))]
use plain as lanes;

/// Portable fallback of the x86-64 lane operations (also compiled for the tests, which check
/// the two against each other).
#[cfg(any(test, not(all(target_arch = "x86_64", target_feature = "sse2"))))]
mod plain {
    use super::Count;

    #[derive(Clone, Copy, Default)]
    pub(super) struct Flag(bool);

    impl Flag {
        #[inline(always)]
        pub(super) fn any(self) -> bool {
            self.0
        }
    }

    #[derive(Clone, Copy, Default)]
    pub(super) struct Max(i16);

    impl Max {
        #[inline(always)]
        pub(super) fn reduce(self) -> i16 {
            self.0
        }
    }

    #[inline(always)]
    pub(super) fn sub<const TRACK: bool>(c: &mut [i16], w: &[i16], hi: i16, seen: &mut Flag) {
        for (c, &w) in c[..8].iter_mut().zip(&w[..8]) {
            seen.0 |= TRACK && *c == hi;
            *c -= w;
        }
    }

    /// [`sub`] on pointers.
    ///
    /// # Safety
    /// `c` must be valid for reads and writes of 8 `i16`, `w` for reads of 8 `i16`.
    #[allow(dead_code)]
    #[inline(always)]
    pub(super) unsafe fn sub_raw<const TRACK: bool>(
        c: *mut i16,
        w: *const i16,
        hi: i16,
        seen: &mut Flag,
    ) {
        // SAFETY: the caller's contract; the two ranges do not overlap (map and kernel).
        let (c, w) = unsafe {
            (
                core::slice::from_raw_parts_mut(c, 8),
                core::slice::from_raw_parts(w, 8),
            )
        };
        sub::<TRACK>(c, w, hi, seen)
    }

    #[inline(always)]
    pub(super) fn add(c: &mut [i16], w: &[i16], acc: &mut Max) {
        for (c, &w) in c[..8].iter_mut().zip(&w[..8]) {
            *c += w;
            acc.0 = acc.0.max(*c);
        }
    }

    /// [`add`] on pointers.
    ///
    /// # Safety
    /// As [`sub_raw`].
    #[allow(dead_code)]
    #[inline(always)]
    pub(super) unsafe fn add_raw(c: *mut i16, w: *const i16, acc: &mut Max) {
        // SAFETY: the caller's contract; the two ranges do not overlap (map and kernel).
        let (c, w) = unsafe {
            (
                core::slice::from_raw_parts_mut(c, 8),
                core::slice::from_raw_parts(w, 8),
            )
        };
        add(c, w, acc)
    }

    #[inline(always)]
    pub(super) fn count(c: &[i16], w: &[i16], value: i16, what: Count) -> u32 {
        c[..8]
            .iter()
            .zip(&w[..8])
            .filter(|&(&c, &w)| match what {
                Count::All => c == value,
                Count::InWindow => w > 0 && c == value,
                Count::WasBeforeSub => w > 0 && c + w == value,
            })
            .count() as u32
    }

    #[inline(always)]
    pub(super) fn ge_mask(c: &[i16], v: i16) -> u32 {
        (0..8).filter(|&i| c[i] >= v).map(|i| 1 << i).sum()
    }

    #[inline(always)]
    pub(super) fn split_at(c: &[i16], v: i16) -> (u32, i16) {
        let below = c[..8].iter().copied().filter(|&x| x < v);
        (ge_mask(c, v), below.fold(super::PAD, i16::max))
    }

    #[inline(always)]
    pub(super) fn eq_mask(c: &[i16], v: i16) -> u32 {
        (0..8).filter(|&i| c[i] == v).map(|i| 1 << i).sum()
    }

    pub(super) fn block_max(map: &[i16], stride: usize) -> i16 {
        (0..8)
            .flat_map(|row| &map[row * stride..][..8])
            .copied()
            .fold(i16::MIN, i16::max)
    }

    pub(super) fn block_count(map: &[i16], stride: usize, v: i16) -> (u32, usize) {
        let mut at = (0..8)
            .flat_map(|row| (0..8).map(move |i| row * stride + i))
            .filter(|&i| map[i] == v);
        let first = at.next();
        (
            u32::from(first.is_some()) + at.count() as u32,
            first.unwrap_or(0),
        )
    }

    pub(super) fn max_of(map: &[i16]) -> i16 {
        map.iter().copied().fold(0, i16::max)
    }
}

impl Stage for Apm {
    type In = Event;
    type Out = Event;

    fn process(&mut self, input: &[Event], out: &mut Vec<Event>) {
        out.reserve(input.len());
        let mut kept = 0usize;
        for e in input {
            if self.attend(e) {
                out.push(*e);
                kept += 1;
            }
        }
        self.stats.count_filter(input.len(), kept);
        self.settle();
    }

    fn stats(&self) -> StageStats {
        self.stats
    }

    fn name(&self) -> &str {
        "apm"
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::event::Timestamp;
    use crate::stage::run_to_end;

    fn ev(t: i64, x: u16, y: u16) -> Event {
        Event::new(Timestamp(t), x, y, true)
    }

    fn apm(w: u16, h: u16, l: u16, n_a: u32, omega: f64) -> Apm {
        Apm::new(SensorSize::new(w, h).unwrap(), ApmParams { l, n_a, omega }).unwrap()
    }

    fn map(a: &Apm) -> Vec<u32> {
        a.omega_map()
    }

    /// Checks the invariants the maximum logic rests on against the map itself: no cell above
    /// `hi`; when `at_hi > 0`, `hi` is the maximum and `at_hi` the number of cells at it; the
    /// witness is a sensor cell; every block bound at least the block's maximum and equal to it
    /// for a block not marked touched; sensor cells in range, padding cells negative and within
    /// `PAD ..= PAD + max_possible`; `max_omega` exact.
    fn assert_consistent(a: &Apm) {
        let sensor: Vec<i16> = (0..a.height)
            .flat_map(|y| &a.map[a.cell(0, y)..][..a.width])
            .copied()
            .collect();
        let max = sensor.iter().copied().max().unwrap();
        assert!(
            a.map.iter().all(|&v| v <= a.hi),
            "a cell above hi ({})",
            a.hi
        );
        if a.at_hi > 0 {
            assert_eq!(a.hi, max);
            let n = a.map.iter().filter(|&&v| v == max).count() as u32;
            assert_eq!(a.at_hi, n, "cells at the maximum {max}");
        }
        let (wy, wx) = (a.witness / a.stride, a.witness % a.stride);
        assert!((a.r..a.r + a.height).contains(&wy) && (a.r..a.r + a.width).contains(&wx));
        let block_rows = a.map.len() / a.stride / BLOCK;
        for (b, &ub) in a.block_ub.iter().enumerate() {
            let (by, bx) = (b / a.block_stride, b % a.block_stride);
            if bx >= a.stride / BLOCK {
                assert_eq!(ub, PAD, "bound of the filler block {b}");
                continue;
            }
            let start = a.block_start(by, bx);
            let exact = (0..BLOCK)
                .flat_map(|row| &a.map[start + row * a.stride..][..BLOCK])
                .copied()
                .fold(i16::MIN, i16::max);
            assert!(
                ub >= exact,
                "block {b}: bound {ub} below its maximum {exact}"
            );
            assert!(a.row_ub[by] >= ub, "row {by}: bound below block {b}'s");
        }
        assert!(a.row_ub[block_rows..].iter().all(|&v| v == PAD));
        assert_eq!(a.max_omega(), max as u32);
        let top = a.params.max_possible() as i16;
        assert!(sensor.iter().all(|&v| (0..=top).contains(&v)));
        let padding = a.map.len() - sensor.len();
        let in_range = a
            .map
            .iter()
            .filter(|&&v| (PAD..=PAD + top).contains(&v))
            .count();
        assert_eq!(in_range, padding, "padding cells out of their range");
    }

    /// Feeds `points` one by one through [`Apm::attend`] (no settling between events), checking
    /// the invariants and every decision against `Ω(u, v) ≥ ω · (max of the map)`.
    fn check_stream(w: u16, h: u16, l: u16, n_a: u32, omega: f64, points: &[(u16, u16)]) {
        let mut a = apm(w, h, l, n_a, omega);
        for (i, &(x, y)) in points.iter().enumerate() {
            let pass = a.attend(&ev(i as i64, x, y));
            assert_consistent(&a);
            let max = a.map.iter().copied().max().unwrap();
            let own = a.omega(x, y);
            assert_eq!(
                pass,
                f64::from(own) >= omega * f64::from(max),
                "event {i} at ({x}, {y}): Ω = {own}, max = {max}"
            );
        }
    }

    #[test]
    fn bounds_counts_and_decisions_stay_consistent() {
        for (w, h, l, omega) in [
            (37, 9, 7, 0.5),
            (16, 5, 40, 0.9),
            (1, 1, 5, 1.0),
            (50, 3, 16, 0.3),
            (30, 30, 5, 0.97),
        ] {
            let mut rng = crate::rng::SeededRng::new(u64::from(w));
            // A hot spot that moves every 100 events, over uniform background: the maximum
            // leaves, ties and moves.
            let points: Vec<(u16, u16)> = (0..600u64)
                .map(|i| {
                    if rng.below(3) == 0 {
                        (
                            rng.below(u64::from(w)) as u16,
                            rng.below(u64::from(h)) as u16,
                        )
                    } else {
                        let (cx, cy) = ((i / 100 * 7) % u64::from(w), (i / 100 * 3) % u64::from(h));
                        (
                            (cx + rng.below(3)).min(u64::from(w) - 1) as u16,
                            (cy + rng.below(2)).min(u64::from(h) - 1) as u16,
                        )
                    }
                })
                .collect();
            check_stream(w, h, l, 50, omega, &points);
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(48))]

        /// The bounds of the maximum kept per event (`hi`, `at_hi`, the witness) stay true and
        /// every decision equals the test against the maximum of the map, on streams that
        /// revisit few pixels (ties, maxima leaving the buffer, windows cut by every border).
        #[test]
        fn bounds_stay_true_on_generated_streams(
            points in proptest::collection::vec((0u16..13, 0u16..7), 0..400),
            l in L_MIN..=L_MAX,
            n_a in N_A_MIN..90,
            omega in proptest::prop_oneof![
                proptest::strategy::Just(0.0),
                proptest::strategy::Just(1.0),
                0.0f64..=1.0
            ],
        ) {
            check_stream(13, 7, l, n_a, omega, &points);
        }

        /// The SIMD lane operations equal the plain loops (and the plain loops what they
        /// mean).
        #[test]
        fn lanes_match_plain_loops(
            cells in proptest::collection::vec(-300i16..300, 8),
            weights in proptest::collection::vec(0i16..41, 8),
            hi in -300i16..300,
            map in proptest::collection::vec(-40i16..40, 0..200),
            block in proptest::collection::vec(-5i16..5, 64..=96),
            stride in 8usize..=12,
        ) {
            let (mut c1, mut c2) = (cells.clone(), cells.clone());
            let (mut f1, mut f2) = (lanes::Flag::default(), plain::Flag::default());
            lanes::sub::<true>(&mut c1, &weights, hi, &mut f1);
            plain::sub::<true>(&mut c2, &weights, hi, &mut f2);
            proptest::prop_assert_eq!(&c1, &c2);
            proptest::prop_assert_eq!(f1.any(), f2.any());
            proptest::prop_assert_eq!(f1.any(), cells.contains(&hi));
            for what in [Count::All, Count::InWindow, Count::WasBeforeSub] {
                proptest::prop_assert_eq!(
                    lanes::count(&c1, &weights, hi, what),
                    plain::count(&c2, &weights, hi, what)
                );
            }
            let was = (0..8).filter(|&i| weights[i] > 0 && cells[i] == hi).count() as u32;
            proptest::prop_assert_eq!(plain::count(&c2, &weights, hi, Count::WasBeforeSub), was);
            let (mut m1, mut m2) = (lanes::Max::default(), plain::Max::default());
            lanes::add(&mut c1, &weights, &mut m1);
            plain::add(&mut c2, &weights, &mut m2);
            proptest::prop_assert_eq!(&c1, &cells);
            proptest::prop_assert_eq!(&c2, &cells);
            proptest::prop_assert_eq!(m1.reduce(), m2.reduce());
            proptest::prop_assert_eq!(m1.reduce(), cells.iter().copied().fold(0, i16::max));
            for what in [Count::All, Count::InWindow] {
                let n = (0..8)
                    .filter(|&i| cells[i] == hi && (what == Count::All || weights[i] > 0))
                    .count() as u32;
                proptest::prop_assert_eq!(lanes::count(&cells, &weights, hi, what), n);
                proptest::prop_assert_eq!(plain::count(&cells, &weights, hi, what), n);
            }
            let ge: u32 = (0..8).filter(|&i| cells[i] >= hi).map(|i| 1 << i).sum();
            let eq: u32 = (0..8).filter(|&i| cells[i] == hi).map(|i| 1 << i).sum();
            proptest::prop_assert_eq!(lanes::ge_mask(&cells, hi), ge);
            proptest::prop_assert_eq!(plain::ge_mask(&cells, hi), ge);
            proptest::prop_assert_eq!(lanes::eq_mask(&cells, hi), eq);
            let below = cells.iter().copied().filter(|&v| v < hi).max().unwrap_or(PAD);
            proptest::prop_assert_eq!(lanes::split_at(&cells, hi), (ge, below));
            proptest::prop_assert_eq!(plain::split_at(&cells, hi), (ge, below));
            proptest::prop_assert_eq!(plain::eq_mask(&cells, hi), eq);
            proptest::prop_assert_eq!(lanes::max_of(&map), plain::max_of(&map));
            proptest::prop_assert_eq!(lanes::max_of(&map), map.iter().copied().fold(0, i16::max));
            if block.len() >= 7 * stride + 8 {
                proptest::prop_assert_eq!(
                    lanes::block_max(&block, stride),
                    plain::block_max(&block, stride)
                );
                let v = block[3 * stride + 5];
                proptest::prop_assert_eq!(
                    lanes::block_count(&block, stride, v),
                    plain::block_count(&block, stride, v)
                );
                let cells: Vec<usize> =
                    (0..8).flat_map(|r| (0..8).map(move |i| r * stride + i)).collect();
                let n = cells.iter().filter(|&&i| block[i] == v).count() as u32;
                let first = cells.iter().copied().find(|&i| block[i] == v).unwrap();
                proptest::prop_assert_eq!(plain::block_count(&block, stride, v), (n, first));
                let m = cells.iter().map(|&i| block[i]).max().unwrap();
                proptest::prop_assert_eq!(plain::block_max(&block, stride), m);
            }
        }
    }

    #[test]
    fn one_event_writes_equation_one_over_its_window() {
        let mut a = apm(20, 20, 5, 50, 0.5);
        run_to_end(&mut a, &[ev(0, 10, 10)]);
        // l = 5: half-width 2, weights 6 − D.
        for y in 0..20u16 {
            for x in 0..20u16 {
                let d = x.abs_diff(10) + y.abs_diff(10);
                let expected = if x.abs_diff(10) <= 2 && y.abs_diff(10) <= 2 {
                    6 - d
                } else {
                    0
                };
                assert_eq!(a.omega(x, y), u32::from(expected));
            }
        }
        assert_eq!(a.max_omega(), 6);
        assert_eq!(a.priority(10, 10), 1.0);
        assert_eq!(a.priority(12, 12), 2.0 / 6.0);
    }

    #[test]
    fn even_l_uses_the_integer_pixels_of_the_real_interval() {
        // l = 6: i ∈ [u − 2.5, u + 2.5] → half-width 2, weights 7 − D, corner weight 3.
        let mut a = apm(20, 20, 6, 50, 0.5);
        run_to_end(&mut a, &[ev(0, 10, 10)]);
        let at = |x: u16, y: u16| a.omega(x, y);
        assert_eq!(at(10, 10), 7);
        assert_eq!(at(12, 12), 3);
        assert_eq!(at(13, 10), 0);
        assert_eq!(at(10, 7), 0);
    }

    #[test]
    fn the_window_is_clipped_at_the_border() {
        let mut a = apm(8, 6, 7, 50, 0.5);
        run_to_end(&mut a, &[ev(0, 0, 0)]);
        let total: u32 = map(&a).iter().sum();
        // Quadrant 0..=3 × 0..=3 of the 7×7 window: Σ (8 − dx − dy).
        let expected: u32 = (0..=3u32)
            .flat_map(|dy| (0..=3u32).map(move |dx| 8 - dx - dy))
            .sum();
        assert_eq!(total, expected);
        assert_consistent(&a);
    }

    #[test]
    fn an_event_leaving_the_buffer_is_subtracted_exactly() {
        let mut a = apm(30, 30, 9, 50, 0.0);
        let first: Vec<Event> = (0..50).map(|i| ev(i, 3 + (i % 5) as u16, 4)).collect();
        run_to_end(&mut a, &first);
        let snapshot = map(&a);
        // 50 more events far away push all the first ones out: their windows are gone.
        let second: Vec<Event> = (0..50).map(|i| ev(100 + i, 25, 25)).collect();
        run_to_end(&mut a, &second);
        assert!(snapshot.iter().any(|&v| v > 0));
        for (i, &v) in map(&a).iter().enumerate() {
            let (x, y) = (i % 30, i / 30);
            if x.abs_diff(25) > 4 || y.abs_diff(25) > 4 {
                assert_eq!(v, 0, "({x}, {y})");
            }
        }
        assert_eq!(a.max_omega(), 50 * 10);
        assert_eq!(a.buffered_len(), 50);
        assert!(a.buffered().all(|p| p == (25, 25)));
    }

    #[test]
    fn the_event_counts_towards_its_own_test() {
        // An isolated event is at the maximum of its own window: it passes even at ω = 1.
        let mut a = apm(40, 40, 5, 50, 1.0);
        let out = run_to_end(&mut a, &[ev(0, 5, 5), ev(1, 30, 30), ev(2, 30, 30)]);
        // The first two each sit at a maximum (6); the third makes (30, 30) the only one (12).
        assert_eq!(out.len(), 3);
        let out = run_to_end(&mut a, &[ev(3, 5, 5)]);
        // (5, 5) now has 12 as well: a tie with the maximum passes.
        assert_eq!(out.len(), 1);
        let out = run_to_end(&mut a, &[ev(4, 6, 5)]);
        // Ω(6, 5) = 5 + 5 + 6 = 16 is below Ω(5, 5) = 6 + 6 + 5 = 17, the new maximum.
        assert!(out.is_empty());
        assert_eq!(a.max_omega(), 17);
    }

    #[test]
    fn omega_bounds_pass_everything_or_only_maxima() {
        let events: Vec<Event> = (0..300)
            .map(|i| ev(i, (i * 7 % 23) as u16, (i * 3 % 17) as u16))
            .collect();
        let mut all = apm(23, 17, 7, 60, 0.0);
        assert_eq!(run_to_end(&mut all, &events).len(), events.len());
        let mut maxima = apm(23, 17, 7, 60, 1.0);
        let out = run_to_end(&mut maxima, &events);
        assert!(!out.is_empty() && out.len() < events.len());
    }

    #[test]
    fn outside_events_touch_nothing_and_are_counted() {
        let mut a = apm(10, 10, 5, 50, 0.5);
        let out = run_to_end(
            &mut a,
            &[ev(0, 10, 3), ev(1, 3, 10), ev(2, u16::MAX, u16::MAX)],
        );
        assert!(out.is_empty());
        assert_eq!(a.outside_sensor(), 3);
        assert_eq!(a.buffered_len(), 0);
        assert!(map(&a).iter().all(|&v| v == 0));
        assert_eq!(a.stats(), StageStats::new(3, 0, 3));
    }

    #[test]
    fn the_largest_map_value_fits_and_is_reached() {
        let p = ApmParams {
            l: L_MAX,
            n_a: N_A_MAX,
            omega: 1.0,
        };
        let mut a = Apm::new(SensorSize::new(3, 2).unwrap(), p).unwrap();
        let events: Vec<Event> = (0..2 * N_A_MAX as i64).map(|i| ev(i, 1, 1)).collect();
        assert_eq!(run_to_end(&mut a, &events).len(), events.len());
        assert_eq!(a.max_omega(), p.max_possible());
        assert!(p.max_possible() <= u32::from(u16::MAX));
    }

    #[test]
    fn rejects_parameters_outside_table_2() {
        let s = SensorSize::DAVIS240;
        let bad = [
            (
                ApmParams {
                    l: 4,
                    ..ApmParams::default()
                },
                "l",
            ),
            (
                ApmParams {
                    l: 41,
                    ..ApmParams::default()
                },
                "l",
            ),
            (
                ApmParams {
                    n_a: 49,
                    ..ApmParams::default()
                },
                "n_a",
            ),
            (
                ApmParams {
                    n_a: 501,
                    ..ApmParams::default()
                },
                "n_a",
            ),
            (
                ApmParams {
                    omega: -0.01,
                    ..ApmParams::default()
                },
                "omega",
            ),
            (
                ApmParams {
                    omega: 1.01,
                    ..ApmParams::default()
                },
                "omega",
            ),
            (
                ApmParams {
                    omega: f64::NAN,
                    ..ApmParams::default()
                },
                "omega",
            ),
        ];
        for (p, name) in bad {
            assert_eq!(Apm::new(s, p).unwrap_err().param, name, "{p:?}");
        }
        for l in L_MIN..=L_MAX {
            Apm::new(
                s,
                ApmParams {
                    l,
                    ..ApmParams::default()
                },
            )
            .unwrap();
        }
    }

    #[test]
    fn reset_empties_the_map() {
        let mut a = apm(10, 10, 5, 50, 0.5);
        run_to_end(&mut a, &[ev(0, 4, 4), ev(1, 5, 4)]);
        a.reset();
        assert_eq!(a.max_omega(), 0);
        assert_eq!(a.buffered_len(), 0);
        assert!(map(&a).iter().all(|&v| v == 0));
        assert_eq!((a.hi, a.at_hi), (0, 0));
        assert_consistent(&a);
        assert_eq!(a.stats(), StageStats::default());
    }
}
