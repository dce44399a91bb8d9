//! The Arc* circle test on eight events at once (AVX-512F, one circle per `i64` lane).
//!
//! [`CircleBatch`] collects the circles of the events that reach the circle test, each gathered
//! from the SAE at that event's own time (right after its own SAE write), so that later writes
//! cannot change a decision; the decision of event `i` sees exactly the SAE after events `≤ i`,
//! as the per-event test does. This is valid for Arc*, whose SAE update does not depend on the
//! decision (the filter and the write come first, see [`arc_star`](super::super::arc_star)).
//!
//! The walk is the references' two-pointer walk ([`walk_newest_segment_len`]) written with
//! mask selects on 8 lanes: the circles are stored lane-interleaved (`soa[k][lane]`, the circle
//! the newest element is found with 8-wide compares, and each step reads the next
//! element of every lane's chosen side with one gather. Times stay `i64`, so the test is exact
//! for any span. The large circle is only walked for the events whose small circle passes
//! (a second queue), as in the per-event test.
//!
//! [`walk_newest_segment_len`]: super::walk_newest_segment_len

use super::{CircleOffsets, length_passes};

/// Lanes per batch (`i64` lanes of a 512-bit vector).
pub(super) const LANES: usize = 8;

/// Circles of up to eight events for one circle size (`N` pixels).
#[derive(Clone, Debug)]
struct Queue<const N: usize> {
    soa: [[i64; LANES]; N],
    event: [usize; LANES],
    len: usize,
}

impl<const N: usize> Queue<N> {
    fn new() -> Self {
        Queue {
            soa: [[0; LANES]; N],
            event: [0; LANES],
            len: 0,
        }
    }
}

/// Deferred Arc* circle tests, eight at a time. See the [module docs](self).
///
/// Use: [`push`](Self::push) each event that reaches the circle test (in stream order, right
/// after its SAE write), then [`finish`](Self::finish) before reading the decisions; every
/// decision is reported once through the `decide(event, is_candidate)` callback, in no
/// particular order.
#[derive(Clone, Debug)]
pub struct CircleBatch {
    small: Queue<16>,
    /// The large circle of each queued small one (gathered at the same time).
    small_large: [[i64; 20]; LANES],
    large: Queue<20>,
}

impl Default for CircleBatch {
    fn default() -> Self {
        Self::new()
    }
}

impl CircleBatch {
    /// An empty batch.
    pub fn new() -> Self {
        CircleBatch {
            small: Queue::new(),
            small_large: [[0; 20]; LANES],
            large: Queue::new(),
        }
    }

    /// Whether this CPU runs the batched walk with AVX-512F (detected at run time; `std` on
    /// x86-64 only). Where it does not, the batch walks each lane with the scalar walk (correct
    /// but slower than [`CircleOffsets::is_candidate`] per event, which callers should use).
    pub fn available() -> bool {
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        {
            std::is_x86_feature_detected!("avx512f")
        }
        #[cfg(not(all(feature = "std", target_arch = "x86_64")))]
        {
            false
        }
    }

    /// Queues the circle test of `event` around `centre` on `plane` (the same-polarity SAE as
    /// it is now), as [`CircleOffsets::is_candidate`] would run it; decisions come through
    /// `decide` when a batch is full. Panics if the 9×9 window around `centre` is not inside
    /// `plane` (as `is_candidate` does).
    #[inline]
    pub fn push(
        &mut self,
        offsets: &CircleOffsets,
        plane: &[i64],
        centre: usize,
        event: usize,
        decide: &mut impl FnMut(usize, bool),
    ) {
        let lo = centre
            .checked_sub(offsets.reach)
            .expect("circle centre within 4 rows of the plane's start");
        let window = &plane[lo..=centre + offsets.reach];
        let small = super::gather::<16, 16>(window, &offsets.small);
        let large = super::gather::<20, 20>(window, &offsets.large);
        let lane = self.small.len;
        for (k, &t) in small.iter().enumerate() {
            self.small.soa[k][lane] = t;
        }
        self.small_large[lane] = large;
        self.small.event[lane] = event;
        self.small.len += 1;
        if self.small.len == LANES {
            self.flush_small(decide);
        }
    }

    /// Decides every queued test.
    pub fn finish(&mut self, decide: &mut impl FnMut(usize, bool)) {
        self.flush_small(decide);
        self.flush_large(decide);
    }

    fn flush_small(&mut self, decide: &mut impl FnMut(usize, bool)) {
        let n = self.small.len;
        if n == 0 {
            return;
        }
        let sizes = lengths::<16>(&self.small.soa, 3);
        self.small.len = 0;
        for lane in 0..n {
            let event = self.small.event[lane];
            if !length_passes(sizes[lane] as usize, 16, 3, 6) {
                decide(event, false);
                continue;
            }
            let slot = self.large.len;
            for (k, &t) in self.small_large[lane].iter().enumerate() {
                self.large.soa[k][slot] = t;
            }
            self.large.event[slot] = event;
            self.large.len += 1;
            if self.large.len == LANES {
                self.flush_large(decide);
            }
        }
    }

    fn flush_large(&mut self, decide: &mut impl FnMut(usize, bool)) {
        let n = self.large.len;
        if n == 0 {
            return;
        }
        let sizes = lengths::<20>(&self.large.soa, 4);
        self.large.len = 0;
        for lane in 0..n {
            decide(
                self.large.event[lane],
                length_passes(sizes[lane] as usize, 20, 4, 8),
            );
        }
    }
}

/// The newest segment's length of the eight circles of `soa` (lanes past a partial batch hold
/// stale circles: their lengths are computed and ignored): the AVX-512F walk where the CPU has
/// it, else the scalar walk lane by lane.
#[inline]
fn lengths<const N: usize>(soa: &[[i64; LANES]; N], min: usize) -> [i64; LANES] {
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    if CircleBatch::available() {
        // SAFETY: AVX-512F is present (checked just above).
        return unsafe { avx512::lengths::<N>(soa, min) };
    }
    scalar_lengths(soa, min)
}

/// [`lengths`] without SIMD: each lane's circle copied out and walked by
/// [`walk_newest_segment_len`](super::walk_newest_segment_len).
pub(super) fn scalar_lengths<const N: usize>(soa: &[[i64; LANES]; N], min: usize) -> [i64; LANES] {
    core::array::from_fn(|lane| {
        // Twice over (the walk indexes up to 2N − 2); 40 covers both circle sizes.
        let mut doubled = [0i64; 40];
        for k in 0..2 * N {
            doubled[k] = soa[k % N][lane];
        }
        match N {
            16 => super::walk_newest_segment_len::<16, 40>(&doubled, min) as i64,
            20 => super::walk_newest_segment_len::<20, 40>(&doubled, min) as i64,
            _ => unreachable!("circles have 16 or 20 pixels"),
        }
    })
}

// The AVX-512 intrinsics are stable since Rust 1.89, above the crate's MSRV (1.85): this
// module does not build with 1.85 (why this experiment was not kept; see the README).
#[cfg(all(feature = "std", target_arch = "x86_64"))]
#[allow(clippy::incompatible_msrv)]
pub(super) mod avx512 {
    use super::LANES;
    use core::arch::x86_64::*;

    /// The references' walk ([`walk_newest_segment_len`](super::super::walk_newest_segment_len))
    /// on eight lane-interleaved circles: `soa[k][lane]` is element `k` (circle order) of circle `lane`.
    ///
    /// Callable only where the CPU supports AVX-512F.
    #[target_feature(enable = "avx512f")]
    pub(crate) fn lengths<const N: usize>(soa: &[[i64; LANES]; N], min: usize) -> [i64; LANES] {
        assert!((2..N).contains(&min));
        let base = soa.as_ptr().cast::<i64>();
        // SAFETY: row `k < N` of `soa` is 8 contiguous `i64`: one unaligned 64-byte load.
        let row = |k: usize| unsafe { _mm512_loadu_si512(soa[k].as_ptr().cast()) };
        let lane = _mm512_setr_epi64(0, 1, 2, 3, 4, 5, 6, 7);
        // Element `ptr[lane] mod N` of every lane, for `ptr` in `0..2N`: index
        // `(ptr mod N)·8 + lane` into the flat `soa` (`ptr − N` wraps to a huge unsigned value
        // when `ptr < N`, so the unsigned minimum is `ptr mod N`).
        let n = _mm512_set1_epi64(N as i64);
        // SAFETY: every `ptr` passed below is in `1..=2N − 2` (see the walk's bounds), so
        // `ptr mod N < N` and every index is below `N·8`, the number of `i64` in `soa`.
        let gather = |ptr: __m512i| unsafe {
            let k = _mm512_min_epu64(ptr, _mm512_sub_epi64(ptr, n));
            _mm512_i64gather_epi64::<8>(_mm512_add_epi64(_mm512_slli_epi64::<3>(k), lane), base)
        };
        let one = _mm512_set1_epi64(1);
        // The newest element: the first strict maximum.
        let mut seg_min = row(0);
        let mut newest = _mm512_setzero_si512();
        for i in 1..N {
            let t = row(i);
            let newer = _mm512_cmpgt_epi64_mask(t, seg_min);
            seg_min = _mm512_mask_mov_epi64(seg_min, newer, t);
            newest = _mm512_mask_mov_epi64(newest, newer, _mm512_set1_epi64(i as i64));
        }
        // left moves down from newest + N − 1, right up from newest + 1: after the N − 2 moves
        // that are read, both stay in newest + 1 ..= newest + N − 1 ⊂ 1 ..= 2N − 2.
        let mut left = _mm512_add_epi64(newest, _mm512_set1_epi64(N as i64 - 1));
        let mut right = _mm512_add_epi64(newest, one);
        let mut lv = gather(left);
        let mut rv = gather(right);
        let (mut lmin, mut rmin) = (lv, rv);
        let mut size = _mm512_set1_epi64(min as i64);
        for it in 1..N {
            // Toward the newer head, ties to the left.
            let go_right = _mm512_cmpgt_epi64_mask(rv, lv);
            let mn = _mm512_mask_mov_epi64(lmin, go_right, rmin);
            if it < min {
                seg_min = _mm512_min_epi64(seg_min, mn);
            } else {
                let val = _mm512_mask_mov_epi64(lv, go_right, rv);
                let include = _mm512_cmpge_epi64_mask(val, seg_min);
                size = _mm512_mask_mov_epi64(size, include, _mm512_set1_epi64(it as i64 + 1));
                seg_min = _mm512_mask_min_epi64(seg_min, include, seg_min, mn);
            }
            if it + 1 < N {
                right = _mm512_mask_add_epi64(right, go_right, right, one);
                left = _mm512_mask_sub_epi64(left, !go_right, left, one);
                let next = gather(_mm512_mask_mov_epi64(left, go_right, right));
                rv = _mm512_mask_mov_epi64(rv, go_right, next);
                rmin = _mm512_mask_min_epi64(rmin, go_right, rmin, next);
                lv = _mm512_mask_mov_epi64(lv, !go_right, next);
                lmin = _mm512_mask_min_epi64(lmin, !go_right, lmin, next);
            }
        }
        let mut out = [0i64; LANES];
        // SAFETY: `out` is 8 `i64`: one unaligned 64-byte store.
        unsafe { _mm512_storeu_si512(out.as_mut_ptr().cast(), size) };
        out
    }
}
