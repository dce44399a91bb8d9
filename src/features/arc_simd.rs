//! The newest and oldest element of a gathered Arc* circle with AVX2 (runtime-detected), the
//! prologue of [`arc`](super::arc)'s walk: the first strict maximum (its index and time) and
//! the minimum of the circle's `N` values, `N` a multiple of 4 (16 and 20).
//!
//! [`extremes`] is the scalar form and the fallback (no AVX2, not x86_64, or without `std`,
//! where the CPU cannot be asked); [`extremes_avx2`] computes the same triple with 4-lane
//! `i64` compares: lane-wise maxima and minima, a horizontal reduction, then the first lane
//! equal to the maximum from the compare masks (`trailing_zeros`). Equal by construction — the
//! maximum and minimum are unique values, and the first index holding the maximum is the first
//! strict maximum of a left-to-right scan — and tested equal on random circles with many ties.

/// `(index of the first strict maximum, maximum, minimum)` of `v[..N]`, scanning left to right.
#[inline(always)]
pub fn extremes<const N: usize>(v: &[i64]) -> (usize, i64, i64) {
    let mut newest_t = v[0];
    let mut oldest = v[0];
    let mut newest = 0;
    for i in 1..N {
        if v[i] > newest_t {
            newest_t = v[i];
            newest = i;
        }
        oldest = oldest.min(v[i]);
    }
    (newest, newest_t, oldest)
}

/// Whether this CPU runs [`extremes_avx2`] (asked once per detector, at construction).
pub fn avx2_available() -> bool {
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    {
        std::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(all(feature = "std", target_arch = "x86_64")))]
    {
        false
    }
}

/// [`extremes`] with AVX2. `v.len() ≥ N`, `N` a positive multiple of 4.
///
/// # Safety
/// The CPU must support AVX2 ([`avx2_available`]).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
pub unsafe fn extremes_avx2<const N: usize>(v: &[i64]) -> (usize, i64, i64) {
    use core::arch::x86_64::*;
    const { assert!(N % 4 == 0 && N > 0 && N <= 32) };
    assert!(v.len() >= N);
    let p = v.as_ptr().cast::<__m256i>();
    // SAFETY (the loads): `v` has at least N elements, read as N / 4 unaligned groups of 4.
    let first = unsafe { _mm256_loadu_si256(p) };
    let (mut mx, mut mn) = (first, first);
    for q in 1..N / 4 {
        let x = unsafe { _mm256_loadu_si256(p.add(q)) };
        mx = _mm256_blendv_epi8(mx, x, _mm256_cmpgt_epi64(x, mx));
        mn = _mm256_blendv_epi8(mn, x, _mm256_cmpgt_epi64(mn, x));
    }
    // Horizontal: swap the 128-bit halves, then the lanes within each half.
    let s = _mm256_permute4x64_epi64::<0b01_00_11_10>(mx);
    mx = _mm256_blendv_epi8(mx, s, _mm256_cmpgt_epi64(s, mx));
    let s = _mm256_permute4x64_epi64::<0b10_11_00_01>(mx);
    mx = _mm256_blendv_epi8(mx, s, _mm256_cmpgt_epi64(s, mx));
    let s = _mm256_permute4x64_epi64::<0b01_00_11_10>(mn);
    mn = _mm256_blendv_epi8(mn, s, _mm256_cmpgt_epi64(mn, s));
    let s = _mm256_permute4x64_epi64::<0b10_11_00_01>(mn);
    mn = _mm256_blendv_epi8(mn, s, _mm256_cmpgt_epi64(mn, s));
    let newest_t = _mm_cvtsi128_si64(_mm256_castsi256_si128(mx));
    let oldest = _mm_cvtsi128_si64(_mm256_castsi256_si128(mn));
    // The first lane holding the maximum (every lane of `mx` holds it now).
    let mut mask = 0u32;
    for q in 0..N / 4 {
        let x = unsafe { _mm256_loadu_si256(p.add(q)) };
        let eq = _mm256_castsi256_pd(_mm256_cmpeq_epi64(x, mx));
        mask |= (_mm256_movemask_pd(eq) as u32) << (4 * q);
    }
    (mask.trailing_zeros() as usize, newest_t, oldest)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn avx2_extremes_equal_the_scalar_scan() {
        if !avx2_available() {
            // Nothing to compare on this CPU: the scalar form is the only one used.
            return;
        }
        let mut rng = crate::rng::SeededRng::new(29);
        for case in 0..100_000u64 {
            let levels = [1, 2, 3, 5, 20, 1 << 20, u64::MAX / 2][(case % 7) as usize];
            let mut v = [0i64; 40];
            for x in &mut v {
                *x = rng.below(levels) as i64 - (levels / 2) as i64;
            }
            if case % 11 == 0 {
                v[(case % 20) as usize] = i64::MIN;
                v[(case % 13) as usize] = i64::MAX;
            }
            // SAFETY: AVX2 checked above.
            unsafe {
                assert_eq!(extremes_avx2::<16>(&v), extremes::<16>(&v), "{v:?}");
                assert_eq!(extremes_avx2::<20>(&v), extremes::<20>(&v), "{v:?}");
            }
        }
    }
}
