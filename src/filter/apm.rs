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
//! 20 500`, fits, and signed 16-bit maxima are SIMD instructions on every x86-64).
//! One event updates at most two windows — `O(l²)` — and nothing else: no pass over the map.
//! The maximum is kept exactly, without rescanning the map: the map is cut into tiles of
//! [`TILE_W`]` × `[`TILE_H`] pixels, and a tile's maximum is recomputed (four 8-lane SIMD
//! maxima) whenever a window touches it — at most `(⌈l / 8⌉ + 1) · (⌈l / 4⌉ + 1)` tiles per
//! window. A count histogram
//! `hist[v]` = number of tiles whose maximum is `v` gives the global maximum: an update can only
//! raise it to the largest tile maximum just recomputed, and after a decrease the new maximum is
//! the first non-empty count walking `hist` down from the old one. The walk is amortised
//! `O(l)`: the maximum rises by at most `l + 1` per event, so it cannot fall by more than that
//! on average. Nothing is allocated per event. `tests/filter_apm.rs` checks the decisions and
//! the maximum after every event against a recomputation of `Ω` from scratch, and against an
//! incremental map that scans the whole map for its maximum.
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
/// Width of the tiles of the map whose maxima are kept, pixels (one 8-lane SIMD vector).
pub const TILE_W: usize = 8;
/// Height of the tiles of the map whose maxima are kept, pixels.
pub const TILE_H: usize = 4;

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
    /// Eq. (1) weights of the full window, row-major, `side` rows of `kstride` values: the
    /// `side` weights, then zeros (so a row can be added in whole 8-lane chunks).
    kernel: Vec<i16>,
    /// Row length of `kernel`: `side + chunk`.
    kstride: usize,
    /// `side` rounded up to a multiple of 8: the width of the chunked row update.
    chunk: usize,
    /// Tiles per row of tiles (`⌈width / TILE_W⌉`).
    tiles_per_row: usize,
    /// Row length of `map`: room for whole tiles and for a chunked row update starting at any
    /// pixel. The padding (columns from `width`, rows from `height`) stays 0.
    stride: usize,
    /// `Ω`, row-major, `stride × (⌈height / TILE_H⌉ · TILE_H)`; every value in
    /// `0 ..= max_possible`.
    map: Vec<i16>,
    /// Maximum of each tile, row-major, `⌈width / TILE_W⌉ × ⌈height / TILE_H⌉`.
    tile_max: Vec<i16>,
    /// `hist[v]` = number of tiles whose maximum is `v`, `v ≤ max_possible`.
    hist: Vec<u32>,
    /// `max Ω`, exact.
    max: u32,
    /// `B^A`: coordinates of the buffered events, a ring of capacity `n^A`.
    ring: Vec<(u16, u16)>,
    /// Next slot of `ring` to write (the oldest event once the ring is full).
    head: usize,
    stats: StageStats,
    outside_sensor: u64,
}

impl Apm {
    /// An APM for events from `sensor`; fails if `params` are out of range.
    pub fn new(sensor: SensorSize, params: ApmParams) -> Result<Self, ParamError> {
        params.validate()?;
        let r = usize::from(params.radius());
        let side = 2 * r + 1;
        let chunk = side.div_ceil(8) * 8;
        let kstride = side + chunk;
        let mut kernel = vec![0i16; side * kstride];
        for dy in 0..side {
            for dx in 0..side {
                let d = dy.abs_diff(r) + dx.abs_diff(r);
                // d ≤ 2r ≤ l − 1, so the weight is at least 2.
                kernel[dy * kstride + dx] = params.weight(d as u16) as i16;
            }
        }
        let (width, height) = (usize::from(sensor.width()), usize::from(sensor.height()));
        let tiles_per_row = width.div_ceil(TILE_W);
        let tile_rows = height.div_ceil(TILE_H);
        let stride = (width + chunk).div_ceil(TILE_W) * TILE_W;
        let mut apm = Apm {
            params,
            sensor,
            width,
            height,
            r,
            kernel,
            kstride,
            chunk,
            tiles_per_row,
            stride,
            map: vec![0; stride * tile_rows * TILE_H],
            tile_max: vec![0; tiles_per_row * tile_rows],
            hist: vec![0; params.max_possible() as usize + 1],
            max: 0,
            ring: Vec::with_capacity(params.n_a as usize),
            head: 0,
            stats: StageStats::default(),
            outside_sensor: 0,
        };
        apm.reset();
        Ok(apm)
    }

    /// Empties the buffer and the map (all zero) and forgets the counts.
    pub fn reset(&mut self) {
        self.map.fill(0);
        self.tile_max.fill(0);
        self.hist.fill(0);
        self.hist[0] = self.tile_max.len() as u32;
        self.max = 0;
        self.ring.clear();
        self.head = 0;
        self.stats = StageStats::default();
        self.outside_sensor = 0;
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

    /// `Ω(x, y)`, the integer sum of Eq. (1) weights (0 off the sensor).
    pub fn omega(&self, x: u16, y: u16) -> u32 {
        if !self.sensor.contains(x, y) {
            return 0;
        }
        self.map[usize::from(y) * self.stride + usize::from(x)] as u32
    }

    /// `Ω` over the whole sensor, row-major, `width × height` (a copy, for inspection).
    pub fn omega_map(&self) -> Vec<u32> {
        self.map
            .chunks_exact(self.stride)
            .take(self.height)
            .flat_map(|row| &row[..self.width])
            .map(|&v| v as u32)
            .collect()
    }

    /// `max Ω` over the sensor (0 while the buffer is empty).
    pub fn max_omega(&self) -> u32 {
        self.max
    }

    /// Normalised priority `Ω(x, y) / max Ω` in `[0, 1]` (0 while the map is empty or off the
    /// sensor).
    pub fn priority(&self, x: u16, y: u16) -> f64 {
        if self.max == 0 {
            return 0.0;
        }
        f64::from(self.omega(x, y)) / f64::from(self.max)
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

    /// Adds (`ADD = true`) or subtracts the window of an event at `(x, y)` and recomputes the
    /// maxima of the tiles it touches, keeping `hist` exact. Returns the largest of those maxima.
    #[inline(always)]
    fn apply<const ADD: bool>(&mut self, x: usize, y: usize) -> i16 {
        let r = self.r;
        let x0 = x.saturating_sub(r);
        let x1 = (x + r).min(self.width - 1);
        let y0 = y.saturating_sub(r);
        let y1 = (y + r).min(self.height - 1);
        let len = x1 - x0 + 1;
        // Column of the kernel that falls on x0: x0 − (x − r).
        let kx = x0 + r - x;
        // Unless the window is cut by the right edge, the kernel row from `kx` on is the
        // window's weights followed by zeros: add a whole chunk (8-lane SIMD; the cells past the
        // window, inside the map's padding if need be, get + 0). At the right edge, exactly `len`.
        let span = if x + r < self.width { self.chunk } else { len };
        let rows = y1 - y0 + 1;
        update_window::<ADD>(
            &mut self.map[y0 * self.stride + x0..],
            self.stride,
            &self.kernel[(y0 + r - y) * self.kstride + kx..],
            self.kstride,
            rows,
            span,
        );
        refresh_tiles(
            &self.map,
            self.stride,
            &mut self.tile_max,
            self.tiles_per_row,
            &mut self.hist,
            (y0 / TILE_H, y1 / TILE_H),
            (x0 / TILE_W, x1 / TILE_W),
        )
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
        let cap = self.params.n_a as usize;
        if self.ring.len() == cap {
            let (ox, oy) = self.ring[self.head];
            self.apply::<false>(usize::from(ox), usize::from(oy));
            self.ring[self.head] = (e.x, e.y);
        } else {
            self.ring.push((e.x, e.y));
        }
        self.head = if self.head + 1 == cap {
            0
        } else {
            self.head + 1
        };
        let (x, y) = (usize::from(e.x), usize::from(e.y));
        let largest = self.apply::<true>(x, y);
        // After the removal the maximum can only have fallen; after the addition it is at most
        // the largest tile maximum just recomputed: walk down from the larger bound to the first
        // occupied value.
        let mut max = self.max.max(largest as u32) as usize;
        while self.hist[max] == 0 {
            max -= 1;
        }
        self.max = max as u32;
        let own = f64::from(self.map[y * self.stride + x]);
        own >= self.params.omega * f64::from(self.max)
    }
}

/// Adds (`ADD`) or subtracts `rows` kernel rows of `span` weights, `kernel` rows `kstride`
/// apart, to / from the map cells starting at `map[0]`, rows `stride` apart: whole 8-lane
/// chunks as SIMD adds, the rest (a window cut by the right edge) one cell at a time.
#[inline(always)]
fn update_window<const ADD: bool>(
    map: &mut [i16],
    stride: usize,
    kernel: &[i16],
    kstride: usize,
    rows: usize,
    span: usize,
) {
    for row in 0..rows {
        let cells = &mut map[row * stride..][..span];
        let k = &kernel[row * kstride..][..span];
        let mut chunks = cells.chunks_exact_mut(8);
        let mut weights = k.chunks_exact(8);
        for (c, w) in (&mut chunks).zip(&mut weights) {
            // Never leaves 0 ..= max_possible: a subtracted window was added when its event
            // arrived, and at most n^A windows are in the map.
            lanes::update::<ADD>(c, w);
        }
        for (c, &w) in chunks.into_remainder().iter_mut().zip(weights.remainder()) {
            *c = if ADD { *c + w } else { *c - w };
        }
    }
}

/// Recomputes the maxima of the tiles `ty ∈ tiles_y`, `tx ∈ tiles_x` (inclusive ranges) and
/// moves their counts in `hist`. Returns the largest of them.
#[inline(always)]
fn refresh_tiles(
    map: &[i16],
    stride: usize,
    tile_max: &mut [i16],
    tiles_per_row: usize,
    hist: &mut [u32],
    tiles_y: (usize, usize),
    tiles_x: (usize, usize),
) -> i16 {
    let mut largest = 0i16;
    for ty in tiles_y.0..=tiles_y.1 {
        for tx in tiles_x.0..=tiles_x.1 {
            let start = ty * TILE_H * stride + tx * TILE_W;
            let new = lanes::tile_max(&map[start..start + (TILE_H - 1) * stride + TILE_W], stride);
            let slot = &mut tile_max[ty * tiles_per_row + tx];
            if *slot != new {
                hist[*slot as usize] -= 1;
                hist[new as usize] += 1;
                *slot = new;
            }
            largest = largest.max(new);
        }
    }
    largest
}

/// The two 8-lane operations of the map: a chunk update and a tile maximum, in SSE2 (part of
/// the x86-64 baseline, so present on every x86-64 target); plain loops elsewhere
/// (`tests`: both give the same maps, see `tiles_histogram_and_maximum_stay_consistent`).
#[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
mod lanes {
    use super::{TILE_H, TILE_W};
    use core::arch::x86_64::{
        _mm_add_epi16, _mm_cvtsi128_si32, _mm_loadu_si128, _mm_max_epi16, _mm_shuffle_epi32,
        _mm_srli_epi32, _mm_storeu_si128, _mm_sub_epi16,
    };

    /// `c[i] ± w[i]` for the first 8 lanes.
    #[inline(always)]
    pub(super) fn update<const ADD: bool>(c: &mut [i16], w: &[i16]) {
        let (c, w) = (&mut c[..8], &w[..8]);
        // SAFETY: SSE2 is enabled (the module's cfg). `c` and `w` are 8 `i16` (16 bytes) each,
        // `c` borrowed mutably; the unaligned load/store intrinsics have no alignment
        // requirement.
        unsafe {
            let (a, b) = (
                _mm_loadu_si128(c.as_ptr().cast()),
                _mm_loadu_si128(w.as_ptr().cast()),
            );
            let v = if ADD {
                _mm_add_epi16(a, b)
            } else {
                _mm_sub_epi16(a, b)
            };
            _mm_storeu_si128(c.as_mut_ptr().cast(), v);
        }
    }

    /// The maximum of the `TILE_W × TILE_H` tile whose rows start at `block[row · stride]`.
    #[inline(always)]
    pub(super) fn tile_max(block: &[i16], stride: usize) -> i16 {
        const _: () = assert!(TILE_W == 8);
        let block = &block[..(TILE_H - 1) * stride + TILE_W];
        // SAFETY: SSE2 is enabled (the module's cfg). Row `row < TILE_H` reads the 8 `i16` at
        // `row · stride ..`, inside `block` (its length was checked above); unaligned loads have
        // no alignment requirement.
        unsafe {
            let p = block.as_ptr();
            let mut m = _mm_loadu_si128(p.cast());
            for row in 1..TILE_H {
                m = _mm_max_epi16(m, _mm_loadu_si128(p.add(row * stride).cast()));
            }
            m = _mm_max_epi16(m, _mm_shuffle_epi32::<0b01_00_11_10>(m));
            m = _mm_max_epi16(m, _mm_shuffle_epi32::<0b10_11_00_01>(m));
            m = _mm_max_epi16(m, _mm_srli_epi32::<16>(m));
            _mm_cvtsi128_si32(m) as i16
        }
    }
}

/// Portable fallback of the x86-64 lane operations.
#[cfg(not(all(target_arch = "x86_64", target_feature = "sse2")))]
mod lanes {
    use super::{TILE_H, TILE_W};

    #[inline(always)]
    pub(super) fn update<const ADD: bool>(c: &mut [i16], w: &[i16]) {
        for (c, &w) in c[..8].iter_mut().zip(&w[..8]) {
            *c = if ADD { *c + w } else { *c - w };
        }
    }

    #[inline(always)]
    pub(super) fn tile_max(block: &[i16], stride: usize) -> i16 {
        (0..TILE_H)
            .flat_map(|row| &block[row * stride..][..TILE_W])
            .fold(0, |m, &v| m.max(v))
    }
}

impl Stage for Apm {
    type In = Event;
    type Out = Event;

    fn process(&mut self, input: &[Event], out: &mut Vec<Event>) {
        out.reserve(input.len());
        let mut kept = 0u64;
        for e in input {
            if self.attend(e) {
                out.push(*e);
                kept += 1;
            }
        }
        self.stats.items_in += input.len() as u64;
        self.stats.items_out += kept;
        self.stats.filtered += input.len() as u64 - kept;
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

    /// Recomputes every tile maximum, the histogram and the maximum from the map.
    fn assert_consistent(a: &Apm) {
        let rows = a.map.len() / a.stride;
        let mut tiles = Vec::new();
        for ty in 0..rows / TILE_H {
            for tx in 0..a.tiles_per_row {
                let mut m = 0i16;
                for y in ty * TILE_H..(ty + 1) * TILE_H {
                    for x in tx * TILE_W..(tx + 1) * TILE_W {
                        m = m.max(a.map[y * a.stride + x]);
                    }
                }
                tiles.push(m);
            }
        }
        assert_eq!(tiles, a.tile_max);
        let mut hist = vec![0u32; a.hist.len()];
        for &t in &tiles {
            hist[t as usize] += 1;
        }
        assert_eq!(hist, a.hist);
        assert_eq!(*tiles.iter().max().unwrap() as u32, a.max_omega());
        assert!(
            a.map
                .iter()
                .all(|&v| (0..=a.params.max_possible() as i16).contains(&v))
        );
        for (y, row) in a.map.chunks_exact(a.stride).enumerate() {
            let from = if y < a.height { a.width } else { 0 };
            assert!(row[from..].iter().all(|&v| v == 0), "padding of row {y}");
        }
    }

    #[test]
    fn tiles_histogram_and_maximum_stay_consistent() {
        for (w, h, l) in [(37, 9, 7), (16, 5, 40), (1, 1, 5), (50, 3, 16)] {
            let mut a = apm(w, h, l, 50, 0.5);
            let mut rng = crate::rng::SeededRng::new(u64::from(w));
            for i in 0..400 {
                let (x, y) = (
                    rng.below(u64::from(w)) as u16,
                    rng.below(u64::from(h)) as u16,
                );
                run_to_end(&mut a, &[ev(i, x, y)]);
                assert_consistent(&a);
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
        // Two 8×4 tiles cover the 8×6 sensor (rows 0–3 and 4–7, padded); the quadrant lies in
        // the first, the second is still 0.
        assert_eq!(a.hist[0], 1);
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
        // 10×10 is covered by 2 × 3 tiles of 8×4, all 0 again.
        assert_eq!(a.hist[0], 6);
        assert_consistent(&a);
        assert_eq!(a.stats(), StageStats::default());
    }
}
