//! The Arc* circle test (Alzugaray & Chli, RA-L 2018, §III), shared by [`arc_star`](super::arc_star)
//! and [`fa_harris`](super::fa_harris)'s candidate selection, exactly as both public references
//! (`arc_star_detector.cc`, `fa_harris_detector.cc`) compute it.
//!
//! Around the event, two Bresenham circles of the same-polarity SAE are read: radius 3 (16 pixels)
//! and radius 4 (20 pixels), in the references' order (clockwise from `(0, +3)` / `(0, +4)` in
//! `(dx, dy)`). On each circle:
//!
//! 1. the arc starts at the newest element (the first strict maximum in circle order), its
//!    neighbours on both sides are read;
//! 2. the arc grows one element at a time toward the side whose next element is newer (ties go
//!    to the left, counter-clockwise side); for the first `min − 1` steps the arc's minimum is
//!    folded into the newest segment's minimum unconditionally;
//! 3. for the remaining steps up to the whole circle, an element newer than or as new as the
//!    segment's minimum extends the newest segment to the current iteration count, folding in the
//!    minimum of the arc on that side (the running minimum of every element read on that side);
//! 4. the circle passes if the newest segment's length is in `[min, max]` (it is at least `min`
//!    by construction) or in `[N − max, N − min]`: `[3, 6] ∪ [10, 13]` for r = 3 and
//!    `[4, 8] ∪ [12, 16]` for r = 4.
//!
//! An event is a candidate if both circles pass (the large one is only read if the small passes).
//!
//! The circle is first gathered (twice over, so the walk needs no modulo) from the 9×9 window
//! around the event, whose bounds are checked once for all 36 reads, and the walk runs on that
//! copy. Three equivalent forms are here, all checked against a transcription of the
//! references' loop: the branchy walk [`branchy_newest_segment_len`] (used: the fastest on real
//! recordings, measured), a branch-free walk with selects [`walk_newest_segment_len`], and a
//! walk-free formulation by counting [`newest_segment_len`].

// Index loops over the circle read best here (the iterator form costs a call per element).
#![allow(clippy::needless_range_loop)]

/// `(dx, dy)` of the radius-3 circle, in the references' order.
pub const SMALL_CIRCLE: [(i32, i32); 16] = [
    (0, 3),
    (1, 3),
    (2, 2),
    (3, 1),
    (3, 0),
    (3, -1),
    (2, -2),
    (1, -3),
    (0, -3),
    (-1, -3),
    (-2, -2),
    (-3, -1),
    (-3, 0),
    (-3, 1),
    (-2, 2),
    (-1, 3),
];

/// `(dx, dy)` of the radius-4 circle, in the references' order.
pub const LARGE_CIRCLE: [(i32, i32); 20] = [
    (0, 4),
    (1, 4),
    (2, 3),
    (3, 2),
    (4, 1),
    (4, 0),
    (4, -1),
    (3, -2),
    (2, -3),
    (1, -4),
    (0, -4),
    (-1, -4),
    (-2, -3),
    (-3, -2),
    (-4, -1),
    (-4, 0),
    (-4, 1),
    (-3, 2),
    (-2, 3),
    (-1, 4),
];

/// Offsets of both circles for one plane stride, taken from the first index of the 9×9 window
/// around the centre (`centre − reach`, `reach = 4·stride + 4`), so that one bounds check of the
/// window covers all 36 reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CircleOffsets {
    /// Every offset is in `0..=2·reach` (built only by [`CircleOffsets::new`]).
    small: [usize; 16],
    large: [usize; 20],
    reach: usize,
}

impl CircleOffsets {
    /// Offsets for planes whose rows are `stride` long.
    pub fn new(stride: usize) -> Self {
        let reach = 4 * stride + 4;
        // dx, dy ∈ [−4, 4], so reach + dy·stride + dx ∈ [0, 2·reach].
        let off = |(dx, dy): (i32, i32)| {
            (reach as isize + dy as isize * stride as isize + dx as isize) as usize
        };
        CircleOffsets {
            small: SMALL_CIRCLE.map(off),
            large: LARGE_CIRCLE.map(off),
            reach,
        }
    }

    /// The Arc* test on `plane` around row-major index `centre`, which must be at least 4 pixels
    /// from every border of a plane with this stride (panics if the 9×9 window around `centre`
    /// is not inside `plane`).
    #[inline]
    pub fn is_candidate(&self, plane: &[i64], centre: usize) -> bool {
        let lo = centre
            .checked_sub(self.reach)
            .expect("circle centre within 4 rows of the plane's start");
        let window = &plane[lo..=centre + self.reach];
        let small = gather::<16, 32>(window, &self.small);
        if !circle_passes::<16, 32>(&small, 3, 6) {
            return false;
        }
        let large = gather::<20, 40>(window, &self.large);
        circle_passes::<20, 40>(&large, 4, 8)
    }
}

/// The circle's values, twice over (so the arc indices need no modulo). `window` is the 9×9
/// window of [`CircleOffsets::is_candidate`]: `2·reach + 1` long.
#[inline(always)]
fn gather<const N: usize, const N2: usize>(window: &[i64], offsets: &[usize; N]) -> [i64; N2] {
    // Every offset is at most 2·reach = window.len() − 1 (see `CircleOffsets::new`); checked
    // here once in debug builds.
    debug_assert!(offsets.iter().all(|&o| o < window.len()));
    let once: [i64; N] = core::array::from_fn(|k| {
        let o = offsets[k];
        // SAFETY: `o ≤ 2·reach` by construction in `CircleOffsets::new` (the only constructor;
        // the fields are private), and `window` has `2·reach + 1` elements
        // (`is_candidate` slices `centre − reach ..= centre + reach`). Tested against the
        // bounds-checked gather in `tests::gather_equals_indexed_reads`.
        unsafe { *window.get_unchecked(o) }
    });
    core::array::from_fn(|k| once[k % N])
}

#[inline(always)]
fn select<T>(c: bool, a: T, b: T) -> T {
    if c { a } else { b }
}

/// Length of the newest segment on one circle, exactly as the references count it.
///
/// The references walk the circle with two pointers, always advancing toward the newer head
/// (ties to the left). That walk is a greedy merge of the right sequence `A` (`a_i`, i-th element
/// clockwise from the newest) and the left sequence `B`, and a greedy merge takes `a_i` before
/// `b_j` exactly when `min(a_1..a_i) > min(b_1..b_j)`: the elements come out sorted by the prefix
/// minimum of their side (descending; ties to the left) — the same prefix minima the references
/// fold into the segment's minimum (`arc_*_min_t`). So the k-th element taken is found by
/// counting, without a serial chain of dependent loads, and since those minima are then
/// non-increasing, the segment's minimum is simply the minimum folded at the last included step:
/// the remaining serial work is one compare and two selects per element.
///
/// Times are compared relative to the newest element as `i32`; circles spanning more than
/// 2³¹ − 1 µs (35 minutes) take the direct walk ([`walk_newest_segment_len`]) instead.
#[inline(always)]
pub fn newest_segment_len<const N: usize, const N2: usize>(v: &[i64; N2], min: usize) -> usize {
    // The newest element: the first strict maximum; and the oldest, to see if i32 suffices.
    let mut newest_t = v[0];
    let mut newest = 0;
    let mut oldest_t = v[0];
    for i in 1..N {
        let t = v[i];
        let newer = t > newest_t;
        newest_t = select(newer, t, newest_t);
        newest = select(newer, i, newest);
        oldest_t = oldest_t.min(t);
    }
    if newest_t.wrapping_sub(oldest_t) as u64 > i32::MAX as u64 {
        return walk_newest_segment_len::<N, N2>(v, min);
    }
    // Sides as ages ≤ 0 relative to the newest; prefix minima padded with i32::MIN (which no
    // age equals, so padding is never counted).
    let mut a = [0i32; 24];
    let mut b = [0i32; 24];
    let mut pa = [i32::MIN; 24];
    let mut pb = [i32::MIN; 24];
    let (mut ma, mut mb) = (0i32, 0i32);
    for i in 1..N {
        let x = (v[newest + i] - newest_t) as i32;
        let y = (v[newest + N - i] - newest_t) as i32;
        ma = ma.min(x);
        mb = mb.min(y);
        a[i - 1] = x;
        b[i - 1] = y;
        pa[i - 1] = ma;
        pb[i - 1] = mb;
    }
    // Merged position (0-based) of each element: its index on its side plus the number of
    // elements of the other side that come before it.
    let lanes = if N <= 16 { 16 } else { 24 };
    let mut xs = [0i32; 48];
    let mut ms = [0i32; 48];
    for i in 0..N - 1 {
        let (qa, qb) = (pa[i], pb[i]);
        let before_a: i32 = pb[..lanes].iter().map(|&y| i32::from(y >= qa)).sum();
        let before_b: i32 = pa[..lanes].iter().map(|&y| i32::from(y > qb)).sum();
        let (ia, ib) = (i + before_a as usize, i + before_b as usize);
        xs[ia] = a[i];
        ms[ia] = qa;
        xs[ib] = b[i];
        ms[ib] = qb;
    }
    // Iteration it (1-based) takes merged element it − 1. Initial expansion: the minimum is that
    // of the first min − 1 elements (non-increasing, so the last of them).
    let mut seg_min = ms[min - 2];
    let mut size = min;
    for it in min..N {
        let include = xs[it - 1] >= seg_min;
        size = select(include, it + 1, size);
        seg_min = select(include, ms[it - 1], seg_min);
    }
    size
}

/// The references' two-pointer walk, written with selects: the fallback of
/// [`newest_segment_len`] for circles spanning more than 2³¹ − 1 µs.
pub fn walk_newest_segment_len<const N: usize, const N2: usize>(
    v: &[i64; N2],
    min: usize,
) -> usize {
    let mut seg_min = v[0];
    let mut newest = 0;
    for i in 1..N {
        let t = v[i];
        let newer = t > seg_min;
        seg_min = select(newer, t, seg_min);
        newest = select(newer, i, newest);
    }
    // Indices into the doubled array: left moves down from newest − 1 + N, right up from
    // newest + 1; after N − 1 steps neither leaves 0 ..< 2N.
    let mut left = newest + N - 1;
    let mut right = newest + 1;
    let mut lv = v[left];
    let mut rv = v[right];
    let mut lmin = lv;
    let mut rmin = rv;
    let mut size = min;
    for it in 1..N {
        let go_right = rv > lv;
        let mn = select(go_right, rmin, lmin);
        if it < min {
            seg_min = seg_min.min(mn);
        } else {
            let val = select(go_right, rv, lv);
            let include = val >= seg_min;
            size = select(include, it + 1, size);
            seg_min = select(include, seg_min.min(mn), seg_min);
        }
        right += usize::from(go_right);
        left -= usize::from(!go_right);
        let next = v[select(go_right, right, left)];
        rv = select(go_right, next, rv);
        rmin = select(go_right, rmin.min(next), rmin);
        lv = select(go_right, lv, next);
        lmin = select(go_right, lmin, lmin.min(next));
    }
    size
}

/// The references' walk with branches, over the gathered circle (the CPU predicts the walk's
/// direction and runs ahead; a misprediction costs a pipeline flush).
#[inline(always)]
pub fn branchy_newest_segment_len<const N: usize, const N2: usize>(
    v: &[i64; N2],
    min: usize,
) -> usize {
    let mut seg_min = v[0];
    let mut newest = 0;
    for i in 1..N {
        if v[i] > seg_min {
            seg_min = v[i];
            newest = i;
        }
    }
    let mut left = newest + N - 1;
    let mut right = newest + 1;
    let (mut lv, mut rv) = (v[left], v[right]);
    let (mut lmin, mut rmin) = (lv, rv);
    let mut size = min;
    for it in 1..N {
        if rv > lv {
            if it < min || rv >= seg_min {
                if it >= min {
                    size = it + 1;
                }
                seg_min = seg_min.min(rmin);
            }
            right += 1;
            rv = v[right];
            rmin = rmin.min(rv);
        } else {
            if it < min || lv >= seg_min {
                if it >= min {
                    size = it + 1;
                }
                seg_min = seg_min.min(lmin);
            }
            left -= 1;
            lv = v[left];
            lmin = lmin.min(lv);
        }
    }
    size
}

/// Whether one circle passes: newest segment in `[min, max]` or `[N − max, N − min]`.
#[inline(always)]
fn circle_passes<const N: usize, const N2: usize>(v: &[i64; N2], min: usize, max: usize) -> bool {
    let size = branchy_newest_segment_len::<N, N2>(v, min);
    // (newest_segment_len and walk_newest_segment_len give the same size; see the tests.)
    size <= max || (size >= N - max && size <= N - min)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A direct transcription of the references' loop (with `%` and branches), to check the
    /// branch-free version against.
    fn reference_len(v: &[i64], min: usize) -> usize {
        let n = v.len();
        let mut seg_min = v[0];
        let mut right = 0;
        for (i, &t) in v.iter().enumerate().skip(1) {
            if t > seg_min {
                seg_min = t;
                right = i;
            }
        }
        let mut left = (right + n - 1) % n;
        right = (right + 1) % n;
        let (mut lv, mut rv) = (v[left], v[right]);
        let (mut lmin, mut rmin) = (lv, rv);
        let mut it = 1;
        while it < min {
            if rv > lv {
                if rmin < seg_min {
                    seg_min = rmin;
                }
                right = (right + 1) % n;
                rv = v[right];
                if rv < rmin {
                    rmin = rv;
                }
            } else {
                if lmin < seg_min {
                    seg_min = lmin;
                }
                left = (left + n - 1) % n;
                lv = v[left];
                if lv < lmin {
                    lmin = lv;
                }
            }
            it += 1;
        }
        let mut size = min;
        while it < n {
            if rv > lv {
                if rv >= seg_min {
                    size = it + 1;
                    if rmin < seg_min {
                        seg_min = rmin;
                    }
                }
                right = (right + 1) % n;
                rv = v[right];
                if rv < rmin {
                    rmin = rv;
                }
            } else {
                if lv >= seg_min {
                    size = it + 1;
                    if lmin < seg_min {
                        seg_min = lmin;
                    }
                }
                left = (left + n - 1) % n;
                lv = v[left];
                if lv < lmin {
                    lmin = lv;
                }
            }
            it += 1;
        }
        size
    }

    fn doubled<const N: usize, const N2: usize>(v: &[i64; N]) -> [i64; N2] {
        let mut d = [0; N2];
        d[..N].copy_from_slice(v);
        d[N..].copy_from_slice(v);
        d
    }

    #[test]
    fn branch_free_expansion_equals_the_reference_loop() {
        let mut rng = crate::rng::SeededRng::new(11);
        for case in 0..100_000 {
            // Few distinct values make ties (the delicate part) common.
            let levels = 1 + (case % 6) as u64;
            let mut a = [0i64; 16];
            for x in &mut a {
                *x = rng.below(levels) as i64;
            }
            let mut b = [0i64; 20];
            for x in &mut b {
                *x = rng.below(levels * 3) as i64;
            }
            assert_eq!(
                newest_segment_len::<16, 32>(&doubled(&a), 3),
                reference_len(&a, 3),
                "{a:?}"
            );
            assert_eq!(
                newest_segment_len::<20, 40>(&doubled(&b), 4),
                reference_len(&b, 4),
                "{b:?}"
            );
            assert_eq!(
                walk_newest_segment_len::<16, 32>(&doubled(&a), 3),
                reference_len(&a, 3),
                "{a:?}"
            );
            assert_eq!(
                branchy_newest_segment_len::<20, 40>(&doubled(&b), 4),
                reference_len(&b, 4),
                "{b:?}"
            );
            assert_eq!(
                branchy_newest_segment_len::<16, 32>(&doubled(&a), 3),
                reference_len(&a, 3),
                "{a:?}"
            );
            // Spans beyond i32 take the walk: same answer.
            let wide = b.map(|t| t * (1 << 33));
            assert_eq!(
                newest_segment_len::<20, 40>(&doubled(&wide), 4),
                reference_len(&wide, 4),
                "{wide:?}"
            );
        }
    }

    #[test]
    fn gather_equals_indexed_reads() {
        // Every stride from 1 (rows shorter than the circle) to a wide sensor, every centre whose
        // 9×9 window is inside the plane: the unchecked gather reads what indexing reads.
        use alloc::vec::Vec;
        let mut rng = crate::rng::SeededRng::new(5);
        for stride in [1usize, 3, 8, 9, 17, 240] {
            let offs = CircleOffsets::new(stride);
            let plane: Vec<i64> = (0..stride * 12 + 20)
                .map(|_| rng.below(1000) as i64)
                .collect();
            for centre in offs.reach..plane.len() - offs.reach {
                let window = &plane[centre - offs.reach..=centre + offs.reach];
                let small = gather::<16, 32>(window, &offs.small);
                for (k, (dx, dy)) in SMALL_CIRCLE.iter().enumerate() {
                    let i = centre as isize + *dy as isize * stride as isize + *dx as isize;
                    assert_eq!(small[k], plane[i as usize]);
                    assert_eq!(small[k + 16], plane[i as usize]);
                }
                let large = gather::<20, 40>(window, &offs.large);
                for (k, (dx, dy)) in LARGE_CIRCLE.iter().enumerate() {
                    let i = centre as isize + *dy as isize * stride as isize + *dx as isize;
                    assert_eq!(large[k], plane[i as usize]);
                    assert_eq!(large[k + 20], plane[i as usize]);
                }
            }
        }
    }

    #[test]
    fn circles_are_bresenham_rings() {
        for (dx, dy) in SMALL_CIRCLE {
            let r2 = dx * dx + dy * dy;
            assert!((8..=10).contains(&r2), "({dx}, {dy})");
        }
        for (dx, dy) in LARGE_CIRCLE {
            let r2 = dx * dx + dy * dy;
            assert!((13..=17).contains(&r2), "({dx}, {dy})");
        }
        let offs = CircleOffsets::new(100);
        assert_eq!(offs.small[0], offs.reach + 300);
        assert_eq!(offs.large[5], offs.reach + 4);
    }

    #[test]
    fn a_newest_arc_of_a_quarter_circle_is_a_candidate_and_a_half_is_not() {
        // Quarter (4 of 16 newest; 5 of 20) → corner-like; half (8 of 16) → edge.
        let mut quarter = [0i64; 16];
        quarter[..4].fill(10);
        assert_eq!(newest_segment_len::<16, 32>(&doubled(&quarter), 3), 4);
        let mut half = [0i64; 16];
        half[..8].fill(10);
        let len = newest_segment_len::<16, 32>(&doubled(&half), 3);
        assert_eq!(len, 8);
        assert!(!(len <= 6 || (10..=13).contains(&len)));
    }
}
