//! FEMF-8N, "Fast Event Match Filtering for Eight-neighbours" (paper 004: "Fast Filtering
//! Method for Event Information in the Spatiotemporal Domain of UAV Dynamic Vision"): events are
//! judged by how well their 8-neighbourhood in one time window matches the same neighbourhood in
//! the window before, measured as a Hamming distance over per-pixel polarity vectors.
//!
//! The paper's equations are unnumbered; below they are numbered in order of appearance:
//! (1) the event polarity, (2) the noise set `E_noise`, (3) the event bar transformation
//! `m = f(x_i, y_j, v_k)`, (4) the Hamming distance `dist_h`, (5) `E* = E − E_noise`, (6) SR, NR,
//! SNR (in [`metrics::denoise`](crate::metrics::denoise)).
//!
//! # The algorithm, step by step as implemented
//!
//! 1. **Time windows.** The time axis is cut into windows of length Δt
//!    ([`window`](Femf8nParams::window), default 10 ms as in the paper's experiments):
//!    window `n` is `[n·Δt, (n + 1)·Δt)` in absolute stream time, so the windows do not depend on
//!    where the stream starts or how it is cut into packets.
//! 2. **Event meta tensor** `T[x, y, v]` per window: for each pixel, its polarity vector `v` of
//!    length `k` ([`k`](Femf8nParams::k), default 5, the paper's recommended value and the one it
//!    times) holds the polarities of the pixel's last `k` events in the window, newest first —
//!    "k = 1 corresponds to using only the last event from the previous time window". Slots
//!    without an event are empty.
//! 3. **Event bar transformation (EBT, eq. 3)** with the event polarity as the principal
//!    sequence: the tensor is flattened so that the `k` slots of one pixel are adjacent — here,
//!    packed into the bits of one 16-bit word (`pol`: bit j = slot j is ON; `valid`: bit j = slot j
//!    holds an event), next to the same pixel's word of the other window. *Note*: eq. 3 as
//!    printed, `m = k·W·H + j·W + i`, makes the slot the slowest index, which contradicts the
//!    sentence beside it ("all events for a given pixel are adjacent in memory") and the paper's
//!    timing table (polarity as principal sequence is the fast layout); this follows the text,
//!    `m = (j·W + i)·k + slot`. The layout changes speed only, never the output.
//! 4. **Event matching (eq. 4).** For an event at `(x, y)` in window A, with B the window before:
//!    `dist_h = Σ_{n=1..8} Σ_{slot<k} [slot differs between A and B at neighbour n]`, the XOR of
//!    the two windows' polarity bits, where an **empty slot counts as differing**. (If empty
//!    slots compared equal, the empty neighbourhood of an isolated noise event would look
//!    perfectly correlated across windows — the opposite of eq. 2, where noise is exactly the
//!    event without correlated neighbours. The paper does not say how empty slots are coded.)
//!    It is computed as `8k − Σ_n popcount(valid_A & valid_B & !(pol_A ^ pol_B))`, with the
//!    paper's bit count, `x &= x − 1` once per set bit. Two liberties, neither changing a
//!    verdict: the loop runs a fixed number of rounds (rounds after `x` reaches zero change
//!    nothing, and a fixed count has no data-dependent branch to mispredict), and that number
//!    is `min(k, 8k − T_dist)`, since counting matches beyond the number the threshold needs
//!    cannot change the outcome (with the default `T_dist` one round decides).
//! 5. **Threshold.** The event is kept iff `dist_h ≤ T_dist` ([`t_dist`](Femf8nParams::t_dist));
//!    otherwise it is noise and removed (eq. 5). The paper gives no value; the default
//!    `T_dist = 8k − 1` keeps an event iff at least one neighbour slot matches across the two
//!    windows: eq. 2's noise set, with "correlated event" read as "a neighbour that fired with the
//!    same polarity, in the same slot, in both adjacent windows". Lower `T_dist` demands more
//!    matches (less noise, less signal).
//! 6. **Decision time.** A window's events are decided when it is complete — when the first
//!    event of a later window arrives, or at [`flush`](Stage::flush) — using the complete tensors
//!    of that window and the one before. If the window before had no events, nothing supports.
//!    The distance depends only on the pixel and the window, so all events of a pixel in one
//!    window share one verdict ("the events in the neighborhood are considered noise").
//!
//! # Latency and the stage interface
//!
//! The stage is event-by-event at its interface: events leave unchanged and **in input order**,
//! each at most one window late. An event at time `t` in window `n` is held until the stream
//! reaches `(n + 1)·Δt`: in stream time it waits between `(n + 1)·Δt − t` and Δt, plus any
//! silence before the next event (no event, no evidence that the window is complete; `flush`
//! decides the open window at once). [`output_watermark`](Stage::output_watermark) returns the
//! time of the oldest held event, so merges downstream wait for it. Memory: two `k`-bit words
//! per pixel and window parity plus one byte of per-pixel match counts (9 bytes per pixel), and
//! the events (and their map indices) of two windows, in buffers that grow to the largest
//! windows seen and are reused — nothing is allocated per event in the steady state.
//!
//! **Cost**: an arriving event shifts itself into its pixel's bar, recounts that pixel's slots
//! matching the window before (the bar before is complete; the count is final after the pixel's
//! last event of the window) into the byte map, and is appended to the window's buffer.
//! Deciding costs, per event, a sum over the 3×3 block of that byte map; leaving the window, two
//! clears and a copy of indices. About 1.5–1.9× the time of [`baf`](super::baf) per event (see
//! the README's performance table), against 8.98 vs 7.08 ms per frame (1.27×) in the paper.
//!
//! # Bad input
//!
//! Events outside the sensor are filtered at once and touch no state
//! ([`Femf8n::outside_sensor`]). An event whose window is earlier than the open one (time went
//! backwards across a window boundary) cannot be judged any more and is filtered at once
//! ([`Femf8n::late`]); within a window, order does not matter. After `flush` the stage may be
//! fed again: later events of the flushed window join it and are decided at its end, the ones
//! already emitted stay decided.

use alloc::vec::Vec;

use super::grid::Bordered;
use super::keep::keep_where;
use crate::event::{Event, SensorSize, TimeDelta, Timestamp};
use crate::params::ParamError;
use crate::stage::{Stage, StageStats};

/// Largest polarity-vector length (the bits of one 16-bit word; the paper uses k ≤ 10).
pub const MAX_K: u8 = 16;

/// Parameters of [`Femf8n`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Femf8nParams {
    /// Window length Δt. Spec name `window_us`; default 10 000 µs (the paper's experiments).
    /// Must be positive.
    pub window: TimeDelta,
    /// Length `k` of the per-pixel polarity vector. Spec name `k`; default 5 (the paper's
    /// recommended value). `1 ≤ k ≤ 16` ([`MAX_K`]).
    pub k: u8,
    /// Hamming-distance threshold: an event is kept iff `dist_h ≤ t_dist`. Spec name `t_dist`;
    /// default `8k − 1` (keep iff at least one slot matches), 39 for `k = 5`. `0 ≤ t_dist < 8k`.
    pub t_dist: u16,
}

impl Default for Femf8nParams {
    fn default() -> Self {
        Femf8nParams::with_k(5)
    }
}

impl Femf8nParams {
    /// The defaults with polarity vectors of length `k` and `t_dist = 8k − 1` (saturating at 0
    /// for an invalid `k = 0`, which [`validate`](Self::validate) rejects).
    pub const fn with_k(k: u8) -> Self {
        Femf8nParams {
            window: TimeDelta::from_micros(10_000),
            k,
            t_dist: (8 * k as u16).saturating_sub(1),
        }
    }

    /// Checks the ranges documented on each field.
    pub fn validate(&self) -> Result<(), ParamError> {
        if !self.window.is_positive() {
            return Err(ParamError::new(
                "femf8n",
                "window_us",
                self.window.as_micros(),
                "> 0",
            ));
        }
        if self.k == 0 || self.k > MAX_K {
            return Err(ParamError::new("femf8n", "k", self.k, "1 ..= 16"));
        }
        if self.t_dist >= 8 * u16::from(self.k) {
            return Err(ParamError::new(
                "femf8n",
                "t_dist",
                self.t_dist,
                "< 8·k (8·k or more would keep everything)",
            ));
        }
        Ok(())
    }
}

/// One pixel's event bar in one window: its `k` slots.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
struct Bar {
    /// Bit j set: slot j holds an event.
    valid: u16,
    /// Bit j set: slot j holds an ON event.
    pol: u16,
}

/// No events (also the frame beyond the sensor: `valid = 0` never matches).
const EMPTY: Bar = Bar { valid: 0, pol: 0 };

/// The window being filled and a cache of its bounds (a subset of the true window, saturated
/// at the ends of time).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Open {
    index: i64,
    start: i64,
    end: i64,
}

/// The FEMF-8N filter stage (spec name `femf8n`). See the [module docs](self).
///
/// State, with `w` the open window: `bars[q][w & 1]` is pixel `q`'s bar in window `w`;
/// `bars[q][(w − 1) & 1]` its bar in window `w − 1` if the window before `w` that had events
/// is `w − 1`, else empty; nothing else is ever non-empty. Bars are cleared pixel by pixel
/// through the events that filled them (`held` for window `w`, `previous` for `w − 1`), so no
/// per-window pass over the sensor is needed and no window stamps are stored.
#[derive(Clone, Debug)]
pub struct Femf8n {
    params: Femf8nParams,
    sensor: SensorSize,
    /// `k` low bits set.
    slots: u16,
    /// Rounds of the bit count: `min(k, need)` (counting past `need` cannot change a verdict).
    rounds: u32,
    /// Matching slots needed to keep an event: `8k − t_dist`.
    need: u32,
    /// Per pixel, the bars of the windows of even and odd index.
    bars: Bordered<[Bar; 2]>,
    /// Per pixel of the open window, its slots matching the window before (updated with each
    /// of its events, returned to 0 when the window is left).
    matches: Bordered<u8>,
    open: Option<Open>,
    /// Events of the open window, in input order (their pixels' bars are set).
    held: Vec<Event>,
    /// How many of `held` have been decided already (by a `flush` inside the window).
    decided: usize,
    /// Time of the oldest undecided held event.
    held_min: Timestamp,
    /// Map indices of `held`, in the same order.
    held_at: Vec<usize>,
    /// Map indices of the events of the window before the open one (their bars are still set).
    previous: Vec<usize>,
    stats: StageStats,
    outside_sensor: u64,
    late: u64,
}

/// The paper's bit count, `x &= x − 1` once per set bit, run for a fixed number of `rounds`:
/// returns `min(popcount(x), rounds)`. Rounds after `x` reaches zero change nothing, so with
/// `rounds ≥ k` this is the exact count; the loop has no data-dependent branch.
#[inline(always)]
fn count_bits(mut x: u16, rounds: u32) -> u32 {
    let mut n = 0;
    for _ in 0..rounds {
        n += u32::from(x != 0);
        x &= x.wrapping_sub(1);
    }
    n
}

impl Femf8n {
    /// A filter for events from `sensor`; fails if `params` are out of range.
    pub fn new(sensor: SensorSize, params: Femf8nParams) -> Result<Self, ParamError> {
        params.validate()?;
        let k = u32::from(params.k);
        Ok(Femf8n {
            params,
            sensor,
            slots: ((1u32 << k) - 1) as u16,
            rounds: k.min(8 * k - u32::from(params.t_dist)),
            need: 8 * k - u32::from(params.t_dist),
            bars: Bordered::new(sensor, [EMPTY; 2], [EMPTY; 2]),
            matches: Bordered::new(sensor, 0, 0),
            open: None,
            held: Vec::new(),
            decided: 0,
            held_min: Timestamp::MAX,
            held_at: Vec::new(),
            previous: Vec::new(),
            stats: StageStats::default(),
            outside_sensor: 0,
            late: 0,
        })
    }

    /// Forgets all windows, held events (without emitting them) and counts.
    pub fn reset(&mut self) {
        self.bars.fill([EMPTY; 2], [EMPTY; 2]);
        self.matches.fill(0, 0);
        self.open = None;
        self.held.clear();
        self.held_at.clear();
        self.decided = 0;
        self.held_min = Timestamp::MAX;
        self.previous.clear();
        self.stats = StageStats::default();
        self.outside_sensor = 0;
        self.late = 0;
    }

    /// The parameters in use.
    pub fn params(&self) -> Femf8nParams {
        self.params
    }

    /// The sensor the filter was built for.
    pub fn sensor(&self) -> SensorSize {
        self.sensor
    }

    /// Events seen outside the sensor (filtered at once).
    pub fn outside_sensor(&self) -> u64 {
        self.outside_sensor
    }

    /// Events that arrived after their window had been decided (filtered at once).
    pub fn late(&self) -> u64 {
        self.late
    }

    /// Events held in the open window, waiting for it to end.
    pub fn held(&self) -> usize {
        self.held.len() - self.decided
    }

    /// Decides every undecided held event (the open window is complete, or flushed) and emits
    /// the kept ones: `dist_h ≤ t_dist` (eq. 4) ⇔ at least `need` matching slots over the 8
    /// neighbours. The per-pixel matching slots are final: each was recomputed when its pixel's
    /// last event of the window arrived.
    fn decide(&mut self, out: &mut Vec<Event>) {
        if self.decided == self.held.len() {
            return;
        }
        let need = self.need;
        let matches = &self.matches;
        let undecided = &self.held[self.decided..];
        let mut at = self.held_at[self.decided..].iter();
        let kept = keep_where(undecided, out, |_| {
            // `held_at` is as long as `held`: one index per event.
            let Some(&c) = at.next() else { return false };
            let [up, row, down] = matches.block(c);
            let sum = u32::from(up[0])
                + u32::from(up[1])
                + u32::from(up[2])
                + u32::from(row[0])
                + u32::from(row[2])
                + u32::from(down[0])
                + u32::from(down[1])
                + u32::from(down[2]);
            sum >= need
        }) as u64;
        self.stats.items_out += kept;
        self.stats.filtered += (self.held.len() - self.decided) as u64 - kept;
        self.decided = self.held.len();
        self.held_min = Timestamp::MAX;
        // `held` stays filled: its events' bars and matches are cleared when the window is left.
    }

    /// Moves on from the open window (decided) to window `next`.
    fn advance(&mut self, out: &mut Vec<Event>, from: Open, next: Open) {
        self.decide(out);
        let a = (from.index & 1) as usize;
        for &c in &self.held_at {
            *self.matches.get_mut(c) = 0;
        }
        // Window from − 1 is no one's previous window any more.
        for &c in &self.previous {
            self.bars.get_mut(c)[a ^ 1] = EMPTY;
        }
        self.previous.clear();
        if next.index == from.index.wrapping_add(1) {
            // `from` becomes the previous window. (Copied rather than swapped, so that each
            // buffer settles at the largest window seen and never reallocates after.)
            self.previous.extend_from_slice(&self.held_at);
        } else {
            // A gap: `from` is not adjacent to `next` either.
            for &c in &self.held_at {
                self.bars.get_mut(c)[a] = EMPTY;
            }
        }
        self.held.clear();
        self.held_at.clear();
        self.decided = 0;
        self.open = Some(next);
    }

    /// The window of time `t` and a cache of its bounds.
    fn window_of(&self, t: i64) -> Open {
        let dt = self.params.window.as_micros();
        let rem = t.rem_euclid(dt);
        Open {
            index: t.div_euclid(dt),
            start: t.saturating_sub(rem),
            end: t.saturating_add(dt - rem),
        }
    }
}

/// The parts of [`Femf8n`] the per-event loop writes, borrowed apart so that the compiler knows
/// they do not alias (and keeps the buffers' lengths in registers).
struct Window<'a> {
    bars: &'a mut Bordered<[Bar; 2]>,
    matches: &'a mut Bordered<u8>,
    held: &'a mut Vec<Event>,
    held_at: &'a mut Vec<usize>,
    held_min: &'a mut Timestamp,
}

/// Records the leading run of `events` that lie on the sensor and inside `open` (its first
/// event must): shifts each into its pixel's bar (slot 0 = newest), recounts the pixel's slots
/// matching its bar in the window before (up to `rounds`), and holds it. Returns the length of
/// the run.
#[inline(always)]
fn fill(w: &mut Window<'_>, events: &[Event], open: Open, slots: u16, rounds: u32) -> usize {
    let a = (open.index & 1) as usize;
    let mut n = 0;
    let mut oldest = *w.held_min;
    for e in events {
        let t = e.t.0;
        let Some(c) = w.bars.index(e.x, e.y) else {
            break;
        };
        // The first event is in `open` (the caller checked, even where the cached bounds are
        // saturated at the ends of time).
        if n > 0 && !(open.start <= t && t < open.end) {
            break;
        }
        let pair = w.bars.get_mut(c);
        let now = &mut pair[a];
        now.valid = ((now.valid << 1) | 1) & slots;
        now.pol = ((now.pol << 1) | u16::from(e.polarity)) & slots;
        let (now, before) = (pair[a], pair[a ^ 1]);
        let m = count_bits(now.valid & before.valid & !(now.pol ^ before.pol), rounds);
        *w.matches.get_mut(c) = m as u8;
        w.held.push(*e);
        w.held_at.push(c);
        oldest = oldest.min(e.t);
        n += 1;
    }
    *w.held_min = oldest;
    n
}

impl Stage for Femf8n {
    type In = Event;
    type Out = Event;

    fn process(&mut self, input: &[Event], out: &mut Vec<Event>) {
        self.stats.items_in += input.len() as u64;
        let mut rest = input;
        while let Some(e) = rest.first() {
            // The slow path, for the first event of a run: off the sensor, late, or opening a
            // window.
            if !self.sensor.contains(e.x, e.y) {
                self.outside_sensor += 1;
                self.stats.filtered += 1;
                rest = &rest[1..];
                continue;
            }
            let t = e.t.0;
            let open = match self.open {
                Some(o) if o.start <= t && t < o.end => o,
                Some(o) => {
                    let next = self.window_of(t);
                    if next.index < o.index {
                        self.late += 1;
                        self.stats.filtered += 1;
                        rest = &rest[1..];
                        continue;
                    }
                    if next.index > o.index {
                        self.advance(out, o, next);
                        next
                    } else {
                        o // same window, outside the cached bounds (the ends of time)
                    }
                }
                None => {
                    let next = self.window_of(t);
                    self.open = Some(next);
                    next
                }
            };
            // The fast path: the run of events on the sensor in this window (at least `e`).
            let n = fill(
                &mut Window {
                    bars: &mut self.bars,
                    matches: &mut self.matches,
                    held: &mut self.held,
                    held_at: &mut self.held_at,
                    held_min: &mut self.held_min,
                },
                rest,
                open,
                self.slots,
                self.rounds,
            );
            rest = &rest[n..];
        }
    }

    fn flush(&mut self, out: &mut Vec<Event>) {
        self.decide(out);
    }

    fn stats(&self) -> StageStats {
        self.stats
    }

    fn name(&self) -> &str {
        "femf8n"
    }

    /// The oldest held event's time (or `input_bound` if nothing is held or it is earlier).
    fn output_watermark(&self, input_bound: Timestamp) -> Timestamp {
        if self.held() == 0 {
            input_bound
        } else {
            self.held_min.min(input_bound)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stage::run_to_end;

    const MS: i64 = 1000;

    fn ev(t: i64, x: u16, y: u16, p: bool) -> Event {
        Event::new(Timestamp(t), x, y, p)
    }

    fn femf(k: u8, t_dist: u16) -> Femf8n {
        Femf8n::new(
            SensorSize::new(10, 10).unwrap(),
            Femf8nParams {
                window: TimeDelta(10 * MS),
                k,
                t_dist,
            },
        )
        .unwrap()
    }

    #[test]
    fn a_neighbour_active_in_both_windows_with_the_same_polarity_supports() {
        let n0 = ev(MS, 4, 5, true); // window 0
        let n1 = ev(11 * MS, 4, 5, true); // window 1, same pixel, same polarity
        let e = ev(12 * MS, 5, 5, false); // window 1, the event judged
        let mut f = femf(1, 7);
        let out = run_to_end(&mut f, &[n0, n1, e]);
        // n0 (window 0) has no window before it; n1's neighbours are silent in window 0; e is
        // supported by (4, 5). Its own polarity plays no part.
        assert_eq!(out, [e]);
        assert_eq!(f.stats(), StageStats::new(3, 1, 2));
    }

    #[test]
    fn opposite_polarity_or_a_gap_between_windows_does_not_support() {
        let e = ev(12 * MS, 5, 5, true);
        let flip = [ev(MS, 4, 5, true), ev(11 * MS, 4, 5, false), e];
        assert!(run_to_end(&mut femf(1, 7), &flip).is_empty());
        let gap = [
            ev(MS, 4, 5, true),
            ev(21 * MS, 4, 5, true),
            ev(22 * MS, 5, 5, true),
        ];
        assert!(run_to_end(&mut femf(1, 7), &gap).is_empty());
    }

    #[test]
    fn slots_align_newest_first_and_k_counts_more_of_them() {
        // Neighbour (4, 5): window 0 ON, OFF; window 1 ON. With k = 1 the last events (OFF vs
        // ON) differ; with k = 2 slot 0 still differs and slot 1 is empty in window 1.
        let base = [
            ev(MS, 4, 5, true),
            ev(2 * MS, 4, 5, false),
            ev(11 * MS, 4, 5, true),
        ];
        let e = ev(12 * MS, 5, 5, true);
        let mut events = base.to_vec();
        events.push(e);
        assert!(run_to_end(&mut femf(1, 7), &events).is_empty());
        assert!(run_to_end(&mut femf(2, 15), &events).is_empty());
        // Add an OFF in window 1: now window 1 is ON, OFF (newest first: OFF, ON) and matches
        // window 0 (OFF, ON) in both slots; k = 1 sees one match, k = 2 two.
        events.insert(3, ev(11 * MS + 500, 4, 5, false));
        assert_eq!(run_to_end(&mut femf(1, 7), &events), [e]);
        assert_eq!(run_to_end(&mut femf(2, 14), &events), [e]); // needs 2 matches
        assert!(run_to_end(&mut femf(1, 6), &events).is_empty()); // needs 2, k = 1 has 1
    }

    #[test]
    fn events_leave_in_order_one_window_late_and_the_watermark_says_so() {
        let mut f = femf(1, 7);
        let mut out = Vec::new();
        let w0 = [ev(MS, 4, 5, true), ev(2 * MS, 5, 5, true)];
        f.process(&w0, &mut out);
        assert!(out.is_empty());
        assert_eq!(f.held(), 2);
        assert_eq!(f.output_watermark(Timestamp(3 * MS)), Timestamp(MS));
        assert_eq!(f.stats().held(), 2);
        // The first event of window 1 decides window 0 (nothing before it: all filtered).
        f.process(&[ev(11 * MS, 4, 5, true)], &mut out);
        assert_eq!(f.held(), 1);
        assert_eq!(f.stats(), StageStats::new(3, 0, 2));
        // In window 1, (4, 5) and (5, 5) fire ON again: each supports the other, and (5, 5)
        // supports its diagonal neighbour (6, 6); flush decides the open window.
        let later = [ev(12 * MS, 6, 6, true), ev(13 * MS, 5, 5, true)];
        f.process(&later, &mut out);
        assert!(out.is_empty());
        f.flush(&mut out);
        assert_eq!(out, [ev(11 * MS, 4, 5, true), later[0], later[1]]);
        assert_eq!(f.output_watermark(Timestamp(99)), Timestamp(99));
        assert!(f.stats().is_conserved());
    }

    #[test]
    fn a_flush_inside_a_window_decides_what_is_held_and_the_window_goes_on() {
        let mut f = femf(1, 7);
        let mut out = Vec::new();
        f.process(&[ev(MS, 4, 5, true), ev(2 * MS, 5, 5, true)], &mut out);
        f.process(&[ev(11 * MS, 4, 5, true)], &mut out);
        f.flush(&mut out); // decides (4, 5) at 11 ms: (5, 5) is not active in window 1 yet
        assert!(out.is_empty());
        assert_eq!(f.held(), 0);
        // More of window 1 after the flush: decided at its end, with everything known then.
        f.process(
            &[ev(13 * MS, 5, 5, true), ev(25 * MS, 0, 0, true)],
            &mut out,
        );
        assert_eq!(out, [ev(13 * MS, 5, 5, true)]);
        f.flush(&mut out);
        assert_eq!(f.stats(), StageStats::new(5, 1, 4));
        // Flushing again changes nothing.
        f.flush(&mut out);
        assert_eq!(f.stats(), StageStats::new(5, 1, 4));
    }

    #[test]
    fn late_off_sensor_and_extreme_events_are_counted_not_panicked_on() {
        let mut f = femf(1, 7);
        let events = [
            ev(i64::MIN, 0, 0, true),
            ev(i64::MIN + 1, 1, 1, true),
            ev(0, 10, 0, true),
            ev(5 * MS, 3, 3, true),
            ev(-5 * MS, 3, 3, true), // an earlier window than the open one
            ev(i64::MAX, 9, 9, false),
            ev(i64::MAX, 8, 9, false),
        ];
        let out = run_to_end(&mut f, &events);
        assert!(out.is_empty());
        assert_eq!(f.outside_sensor(), 1);
        assert_eq!(f.late(), 1);
        assert_eq!(f.stats(), StageStats::new(7, 0, 7));
        for w in [1, 3, 7, 1_000_003] {
            let mut f = Femf8n::new(
                SensorSize::new(3, 3).unwrap(),
                Femf8nParams {
                    window: TimeDelta(w),
                    ..Femf8nParams::default()
                },
            )
            .unwrap();
            run_to_end(&mut f, &events);
            assert!(f.stats().is_conserved());
        }
    }

    #[test]
    fn parameters_are_validated() {
        let s = SensorSize::DAVIS240;
        assert_eq!(Femf8nParams::default(), Femf8nParams::with_k(5));
        assert_eq!(Femf8nParams::default().t_dist, 39);
        let bad = |p: Femf8nParams| Femf8n::new(s, p).unwrap_err().param;
        assert_eq!(bad(Femf8nParams::with_k(0)), "k");
        assert_eq!(bad(Femf8nParams::with_k(33)), "k");
        assert!(Femf8n::new(s, Femf8nParams::with_k(16)).is_ok());
        assert_eq!(bad(Femf8nParams::with_k(17)), "k");
        assert_eq!(
            bad(Femf8nParams {
                t_dist: 40,
                ..Femf8nParams::default()
            }),
            "t_dist"
        );
        assert_eq!(
            bad(Femf8nParams {
                window: TimeDelta(-1),
                ..Femf8nParams::default()
            }),
            "window_us"
        );
    }
}
