//! Dense kernels of the MSCKF's batched update ([`msckf`](super::msckf)), on column-major
//! blocks of preallocated matrices: Cholesky factorisation and triangular solves, and a
//! matrix product that accumulates into its output. They allocate nothing — nalgebra's own
//! product of dynamic matrices hands large products to `matrixmultiply`, which allocates its
//! packing buffers on every call.

use nalgebra::DMatrix;

/// A column-major block of a slice: element `(i, j)` at `offset + i + j · ld`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Block {
    /// Index of element `(0, 0)`.
    pub offset: usize,
    /// Leading dimension (the stride between columns).
    pub ld: usize,
}

macro_rules! gemm_body {
    ($g:expr, $madd:expr) => {{
        let GemmOperands {
            m,
            n,
            k,
            alpha,
            a: lhs,
            b,
            bb,
            c,
            cb,
            pack,
        }: GemmOperands = $g;
        let madd = $madd;
        // Panels of 8 rows of A, packed contiguously (`panel[8l + t] = A[i + t, l]`, in L1),
        // times tiles of 4 columns of B: an 8 × 4 tile of C in eight four-lane accumulators.
        // The edges go through the same tile: the last panel (m mod 8 rows) is padded with
        // zero rows, the last n mod 4 columns of B are copied into `bpad` (`bpad[lk + l] =
        // B[l, n4 + q]`) padded with zero columns, and only the tile's rows and columns inside
        // C are written.
        let (panel_buf, rest) = pack.split_at_mut(8 * k);
        let bpad = &mut rest[..4 * k];
        pad_last_columns(b, bb, k, n, n - n % 4, bpad);
        let mut i = 0;
        while i < m {
            let mr = (m - i).min(8);
            let panel = lhs_panel(lhs, i, mr, k, panel_buf);
            let mut j = 0;
            while j < n {
                let nr = (n - j).min(4);
                let bcol = |q: usize| {
                    if nr == 4 {
                        &b[bb.offset + (j + q) * bb.ld..][..k]
                    } else {
                        &bpad[q * k..(q + 1) * k]
                    }
                };
                let (mut c0, mut c1, mut c2, mut c3) = ([0.0f64; 8], [0.0; 8], [0.0; 8], [0.0; 8]);
                for ((((col, &x0), &x1), &x2), &x3) in panel
                    .chunks_exact(8)
                    .zip(bcol(0))
                    .zip(bcol(1))
                    .zip(bcol(2))
                    .zip(bcol(3))
                {
                    for t in 0..8 {
                        c0[t] = madd(col[t], x0, c0[t]);
                        c1[t] = madd(col[t], x1, c1[t]);
                        c2[t] = madd(col[t], x2, c2[t]);
                        c3[t] = madd(col[t], x3, c3[t]);
                    }
                }
                for (q, accq) in [c0, c1, c2, c3].iter().enumerate().take(nr) {
                    let o = cb.offset + i + (j + q) * cb.ld;
                    for (x, y) in c[o..o + mr].iter_mut().zip(accq) {
                        *x = madd(alpha, *y, *x);
                    }
                }
                j += 4;
            }
            i += 8;
        }
    }};
}

/// The left factor `A` of a product: a block of a column-major slice (packed by the product,
/// one 8-row panel at a time), or already packed in 8-row panels:
/// panel `p` (rows `8p..8p + 8`, zero-padded) at `ap[stride · p..]`, element `(8p + t, l)` at
/// `ap[stride · p + 8l + t]`.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Lhs<'a> {
    Block(&'a [f64], Block),
    Panels(&'a [f64], usize),
}

/// The operands of the product `C += α A B` ([`gemm_acc`]), written once for every build:
/// `A` m × k (an [`Lhs`]), `B` k × n the block `bb` of `b`, `C` m × n the block `cb` of `c`;
/// `pack` is scratch of at least `16 k`.
#[derive(Debug)]
pub(crate) struct GemmOperands<'a> {
    /// Rows of `A` and `C`.
    pub m: usize,
    /// Columns of `B` and `C`.
    pub n: usize,
    /// Columns of `A`, rows of `B`.
    pub k: usize,
    /// The factor `α`.
    pub alpha: f64,
    /// `A`.
    pub a: Lhs<'a>,
    /// The slice holding `B`.
    pub b: &'a [f64],
    /// `B`'s block of `b`.
    pub bb: Block,
    /// The slice holding `C`.
    pub c: &'a mut [f64],
    /// `C`'s block of `c`.
    pub cb: Block,
    /// Scratch of at least `16 k`.
    pub pack: &'a mut [f64],
}

/// Copies the last `n − n_full` columns of `B` into `bpad` (`bpad[qk + l] = B[l, n_full + q]`),
/// padded with zero columns, for the products' last, partial tile of columns.
#[inline(always)]
fn pad_last_columns(b: &[f64], bb: Block, k: usize, n: usize, n_full: usize, bpad: &mut [f64]) {
    if n_full < n {
        bpad.fill(0.0);
        for (q, dst) in bpad.chunks_exact_mut(k.max(1)).take(n - n_full).enumerate() {
            let o = bb.offset + (n_full + q) * bb.ld;
            dst[..k].copy_from_slice(&b[o..o + k]);
        }
    }
}

/// The 8-row panel of `A` at row `i` (`mr ≤ 8` rows inside `A`): already packed, or packed
/// into `panel_buf` (`panel[8l + t] = A[i + t, l]`, zero rows below `mr`).
#[inline(always)]
fn lhs_panel<'a>(
    lhs: Lhs<'a>,
    i: usize,
    mr: usize,
    k: usize,
    panel_buf: &'a mut [f64],
) -> &'a [f64] {
    match lhs {
        Lhs::Panels(ap, stride) => &ap[stride * (i / 8)..][..8 * k],
        Lhs::Block(a, ab) => {
            for (l, dst) in panel_buf.chunks_exact_mut(8).enumerate() {
                let o = ab.offset + l * ab.ld + i;
                if mr == 8 {
                    // A fixed-length copy: inlined, not a call to `memmove`.
                    dst.copy_from_slice(&a[o..o + 8]);
                } else {
                    for (t, x) in dst.iter_mut().enumerate() {
                        *x = if t < mr { a[o + t] } else { 0.0 };
                    }
                }
            }
            panel_buf
        }
    }
}

/// `C += α A B` ([`GemmOperands`]: `A` m × k, given as [`Lhs`], `B` k × n and `C` m × n
/// blocks of their slices; `pack` scratch of at least `16 k`). Dispatched at run time to an
/// AVX-512 build, else an AVX2/FMA build, else a plain one — the same sums, in the same
/// order, whichever build runs and whichever way `A` comes (bit-identical results). Panics
/// if a block runs past its slice (a caller's sizing error, never data-dependent).
pub(crate) fn gemm_acc(g: GemmOperands) {
    dispatch!(
        (g);
        #[cfg(evstream_avx512)] ["avx512f"] => gemm_lhs_avx512,
        ["avx2", "fma"] => gemm_lhs_fma;
        else gemm_lhs_plain
    )
}

/// One 8 × `NR` tile of `C` for the AVX-512 build of [`gemm_acc`]: `Σ_l panel[lda l..lda l +
/// 8] · cols[q][l]` for each column `q`, in `NR` eight-lane accumulators (one register each),
/// fused multiply-adds in the order of `l` — the same sums, in the same order and with the
/// same roundings, as the AVX2/FMA build's.
///
/// Column `l` of the 8-row panel of `A` is `panel[lda l..lda l + 8]` (`lda = 8`: packed;
/// the leading dimension of `A`: read in place). Element `l` of column `q` is
/// `cols[q][BS l]` (`BS = 1`: a column of `B`; `BS = 8`: a column of a packed panel,
/// [`Lhs::Panels`]).
///
/// # Safety
/// The CPU supports AVX-512F; `panel` is valid for `lda (k − 1) + 8` reads and each
/// `cols[q]` for `BS (k − 1) + 1` reads.
#[cfg(all(feature = "std", target_arch = "x86_64", evstream_avx512))]
#[allow(clippy::incompatible_msrv)] // Rust ≥ 1.89 only: `evstream_avx512` (build.rs).
#[target_feature(enable = "avx512f")]
#[inline]
unsafe fn tile_avx512<const NR: usize, const BS: usize>(
    (panel, lda): (*const f64, usize),
    cols: &[*const f64; NR],
    k: usize,
) -> [core::arch::x86_64::__m512d; NR] {
    use core::arch::x86_64::*;
    let mut acc = [_mm512_setzero_pd(); NR];
    for l in 0..k {
        // SAFETY: `lda l + 8 ≤ lda (k − 1) + 8` and `l < k`: inside the ranges the caller
        // guarantees.
        let x = unsafe { _mm512_loadu_pd(panel.add(lda * l)) };
        for q in 0..NR {
            // SAFETY: as above (`BS l` below the `BS (k − 1) + 1` elements guaranteed).
            let y = unsafe { _mm512_set1_pd(*cols[q].add(BS * l)) };
            acc[q] = _mm512_fmadd_pd(x, y, acc[q]);
        }
    }
    acc
}

/// [`gemm_acc`] with AVX-512 (eight lanes): 8-row panels of `A` packed as in the other
/// builds, times tiles of 8 columns of `B` (4 for a last group of at most 4), an 8 × 8 tile
/// of `C` in eight registers. Each element of `C` gets the same fused multiply-adds in the
/// same order as in [`gemm_lhs_fma`], so both give bit-identical results (tested). `pack` is
/// scratch of at least `16 k`.
#[cfg(all(feature = "std", target_arch = "x86_64", evstream_avx512))]
#[allow(clippy::incompatible_msrv)] // Rust ≥ 1.89 only: `evstream_avx512` (build.rs).
#[target_feature(enable = "avx512f")]
fn gemm_lhs_avx512(g: GemmOperands) {
    let GemmOperands {
        m,
        n,
        k,
        alpha,
        a: lhs,
        b,
        bb,
        c,
        cb,
        pack,
    } = g;
    use core::arch::x86_64::*;
    let (panel_buf, rest) = pack.split_at_mut(8 * k);
    let bpad = &mut rest[..8 * k];
    let n8 = n - n % 8;
    pad_last_columns(b, bb, k, n, n8, bpad);
    let va = _mm512_set1_pd(alpha);
    let mut i = 0;
    while i < m {
        let mr = (m - i).min(8);
        // Two full 8-row panels at a time where there are two (16 × 8 tiles: each broadcast
        // of B used twice), else one. A full panel of a block of `A` is read in place (its
        // columns are 8 contiguous elements, `ab.ld` apart), not packed; the others are
        // packed as in the other builds (the same values either way). Each pointer comes
        // from a bounds-checked slice of the `lda (k − 1) + 8` elements read.
        let two = m - i >= 16 && k > 0;
        let (a0, a1, lda): (*const f64, *const f64, usize) = match lhs {
            Lhs::Block(a, ab) if two => {
                let s = &a[ab.offset + i..][..(k - 1) * ab.ld + 16];
                (s.as_ptr(), s[8..].as_ptr(), ab.ld)
            }
            Lhs::Panels(ap, stride) if two => (
                ap[stride * (i / 8)..][..8 * k].as_ptr(),
                ap[stride * (i / 8 + 1)..][..8 * k].as_ptr(),
                8,
            ),
            Lhs::Block(a, ab) if mr == 8 && k > 0 => {
                let p = a[ab.offset + i..][..(k - 1) * ab.ld + 8].as_ptr();
                (p, p, ab.ld)
            }
            _ => {
                let p = lhs_panel(lhs, i, mr, k, panel_buf).as_ptr();
                (p, p, 8)
            }
        };
        let mut j = 0;
        while j < n {
            let nr = (n - j).min(8);
            // Each column pointer comes from a bounds-checked slice of `k` elements.
            let col = |q: usize| -> *const f64 {
                if nr == 8 {
                    b[bb.offset + (j + q) * bb.ld..][..k].as_ptr()
                } else {
                    bpad[q * k..(q + 1) * k].as_ptr()
                }
            };
            // Rows `i0..i0 + rows` of the tile's column `q` (lanes by mask): `C ← fmadd(α,
            // acc, C)`, the bits of `alpha.mul_add(acc, C)`.
            let mut put = |i0: usize, rows: usize, q: usize, acc: __m512d| {
                let o = cb.offset + i0 + (j + q) * cb.ld;
                let cs = &mut c[o..o + rows];
                let mask = ((1u32 << rows) - 1) as u8;
                // SAFETY: `cs` is `rows` elements long (bounds-checked just above) and only
                // its lanes `t < rows` are loaded and stored (mask).
                unsafe {
                    let cv = _mm512_maskz_loadu_pd(mask, cs.as_ptr());
                    _mm512_mask_storeu_pd(cs.as_mut_ptr(), mask, _mm512_fmadd_pd(va, acc, cv));
                }
            };
            if nr > 4 {
                let cols = [
                    col(0),
                    col(1),
                    col(2),
                    col(3),
                    col(4),
                    col(5),
                    col(6),
                    col(7),
                ];
                if two {
                    // SAFETY: the CPU supports AVX-512F (this function's feature); `a0`, `a1`
                    // point at `lda (k − 1) + 8` elements and each column pointer at `k`
                    // elements (`col`).
                    let (acc0, acc1) = unsafe { tile2_avx512::<1>((a0, a1, lda), &cols, k) };
                    for q in 0..nr {
                        put(i, 8, q, acc0[q]);
                        put(i + 8, 8, q, acc1[q]);
                    }
                } else {
                    // SAFETY: as above, for `a0`.
                    let acc = unsafe { tile_avx512::<8, 1>((a0, lda), &cols, k) };
                    for (q, &x) in acc.iter().enumerate().take(nr) {
                        put(i, mr, q, x);
                    }
                }
            } else {
                // At most 4 columns left: the padded 4-column tile (`bpad` has 8 columns).
                let cols = [col(0), col(1), col(2), col(3)];
                for (i0, ap) in [(i, a0), (i + 8, a1)]
                    .into_iter()
                    .take(1 + usize::from(two))
                {
                    // SAFETY: as above.
                    let acc = unsafe { tile_avx512::<4, 1>((ap, lda), &cols, k) };
                    for (q, &x) in acc.iter().enumerate().take(nr) {
                        put(i0, if two { 8 } else { mr }, q, x);
                    }
                }
            }
            j += 8;
        }
        i += if two { 16 } else { 8 };
    }
}

/// [`gemm_acc`] for any CPU.
#[inline]
fn gemm_lhs_plain(g: GemmOperands) {
    gemm_body!(g, |x: f64, y: f64, z: f64| x * y + z);
}

/// [`gemm_acc`] compiled for AVX2 and FMA.
#[cfg(all(feature = "std", target_arch = "x86_64"))]
#[target_feature(enable = "avx2,fma")]
fn gemm_lhs_fma(g: GemmOperands) {
    gemm_body!(g, |x: f64, y: f64, z: f64| x.mul_add(y, z));
}

/// The symmetric downdate `P ← P − Y Yᵀ` of the leading `d × d` block of `p` (leading
/// dimension `pd`), `Y` d × k given packed in 8-row panels (`yp`, [`Lhs::Panels`]' layout with stride `8k`, as
/// [`solve_lower_t_right`] leaves it): the upper triangle by
/// 8 × 8 tiles from the diagonal on, each tile's new values also written to its mirror
/// image below the diagonal in the same pass — `P` is left exactly symmetric, its lower
/// triangle a copy of the upper (what a product on the upper triangle followed by
/// [`mirror_upper`] gives, without the second pass over `P`). Element `(i, j)`, `i ≤ j`,
/// is `P_ij − Σ_l Y_il Y_jl` summed in the order of `l` by fused multiply-adds, exactly as
/// [`gemm_acc`] with `α = −1` computes it (AVX-512 or AVX2/FMA build, dispatched at run
/// time; a plain build otherwise).
pub(crate) fn downdate_sym(p: &mut [f64], pd: usize, d: usize, yp: &[f64], k: usize) {
    dispatch!(
        (p, pd, d, yp, k);
        #[cfg(evstream_avx512)] ["avx512f"] => downdate_sym_avx512,
        ["avx2", "fma"] => downdate_sym_fma;
        else downdate_sym_plain
    )
}

/// Writes one 8 × 8 tile of [`downdate_sym`]: rows `i0..i0 + mr`, columns `j0..j0 + nr`,
/// `P ← P − acc` (`acc[q][t]` for element `(i0 + t, j0 + q)`, by `madd(−1, acc, P)`), then
/// the mirror image of the tile's upper-triangle part.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn put_sym_tile(
    p: &mut [f64],
    pd: usize,
    (i0, mr): (usize, usize),
    (j0, nr): (usize, usize),
    acc: &[[f64; 8]; 8],
    madd: impl Fn(f64, f64, f64) -> f64,
) {
    // The new values, transposed: `newt[t][q]` for element `(i0 + t, j0 + q)`.
    let mut newt = [[0.0f64; 8]; 8];
    for (q, accq) in acc.iter().enumerate().take(nr) {
        let o = i0 + (j0 + q) * pd;
        for (t, x) in p[o..o + mr].iter_mut().enumerate() {
            *x = madd(-1.0, accq[t], *x);
            newt[t][q] = *x;
        }
    }
    // `(j0 + q, i0 + t) ← (i0 + t, j0 + q)` where `i0 + t < j0 + q`.
    for (t, row) in newt.iter().enumerate().take(mr) {
        let o = j0 + (i0 + t) * pd;
        for (q, x) in p[o..o + nr].iter_mut().enumerate() {
            if i0 + t < j0 + q {
                *x = row[q];
            }
        }
    }
}

macro_rules! downdate_body {
    ($p:expr, $pd:expr, $d:expr, $yp:expr, $k:expr, $madd:expr) => {{
        let (p, pd, d, yp, k): (&mut [f64], usize, usize, &[f64], usize) = ($p, $pd, $d, $yp, $k);
        let madd = $madd;
        let panels = d.div_ceil(8);
        let panel = |q: usize| &yp[8 * k * q..8 * k * (q + 1)];
        for pi in 0..panels {
            let (i0, a) = (8 * pi, panel(pi));
            for pj in pi..panels {
                let (j0, b) = (8 * pj, panel(pj));
                // Two 8 × 4 halves of the tile: eight four-lane accumulators each.
                let mut acc = [[0.0f64; 8]; 8];
                for half in 0..2 {
                    let (mut c0, mut c1, mut c2, mut c3) =
                        ([0.0f64; 8], [0.0; 8], [0.0; 8], [0.0; 8]);
                    for (col, row) in a.chunks_exact(8).zip(b.chunks_exact(8)) {
                        let (x0, x1, x2, x3) = (
                            row[4 * half],
                            row[4 * half + 1],
                            row[4 * half + 2],
                            row[4 * half + 3],
                        );
                        for t in 0..8 {
                            c0[t] = madd(col[t], x0, c0[t]);
                            c1[t] = madd(col[t], x1, c1[t]);
                            c2[t] = madd(col[t], x2, c2[t]);
                            c3[t] = madd(col[t], x3, c3[t]);
                        }
                    }
                    acc[4 * half..4 * half + 4].copy_from_slice(&[c0, c1, c2, c3]);
                }
                put_sym_tile(
                    p,
                    pd,
                    (i0, (d - i0).min(8)),
                    (j0, (d - j0).min(8)),
                    &acc,
                    madd,
                );
            }
        }
    }};
}

/// [`downdate_sym`] for any CPU.
pub(crate) fn downdate_sym_plain(p: &mut [f64], pd: usize, d: usize, yp: &[f64], k: usize) {
    downdate_body!(p, pd, d, yp, k, |x: f64, y: f64, z: f64| x * y + z);
}

/// [`downdate_sym`] compiled for AVX2 and FMA.
#[cfg(all(feature = "std", target_arch = "x86_64"))]
#[target_feature(enable = "avx2,fma")]
fn downdate_sym_fma(p: &mut [f64], pd: usize, d: usize, yp: &[f64], k: usize) {
    downdate_body!(p, pd, d, yp, k, |x: f64, y: f64, z: f64| x.mul_add(y, z));
}

/// [`downdate_sym`] with AVX-512: each tile in eight eight-lane accumulators
/// ([`tile_avx512`] on two packed panels, the second read by columns of stride 8).
#[cfg(all(feature = "std", target_arch = "x86_64", evstream_avx512))]
#[allow(clippy::incompatible_msrv)] // Rust ≥ 1.89 only: `evstream_avx512` (build.rs).
#[target_feature(enable = "avx512f")]
fn downdate_sym_avx512(p: &mut [f64], pd: usize, d: usize, yp: &[f64], k: usize) {
    use core::arch::x86_64::*;
    let panels = d.div_ceil(8);
    let panel = |q: usize| &yp[8 * k * q..8 * k * (q + 1)];
    let put = |p: &mut [f64], pi: usize, pj: usize, acc: [__m512d; 8]| {
        let (i0, j0) = (8 * pi, 8 * pj);
        // Every tile (diagonal and edge ones too, by masks): written and mirrored in
        // registers.
        // SAFETY: the CPU supports AVX-512F (this function's feature).
        unsafe { put_tile_avx512(p, pd, (i0, (d - i0).min(8)), (j0, (d - j0).min(8)), &acc) };
    };
    let mut pi = 0;
    while pi < panels {
        // Two row panels at a time where there are two: a 16 × 8 tile in sixteen registers,
        // each broadcast of B used twice (the tile below the diagonal at `pj = pi` is
        // computed and dropped).
        let two = pi + 1 < panels;
        let (a0, a1) = (panel(pi), panel(if two { pi + 1 } else { pi }));
        for pj in pi..panels {
            // Column q of the tile's B is `b[q + 8l]`: `b` is `8k` long, so each pointer
            // `b[q..]` has at least `8 (k − 1) + 1` elements (k ≥ 1; for k = 0 none is read).
            let bp = panel(pj).as_ptr();
            let cols: [*const f64; 8] = core::array::from_fn(|q| bp.wrapping_add(q));
            if two {
                // SAFETY: the CPU supports AVX-512F (this function's feature); `a0`, `a1`
                // are `8k` long and each column pointer is valid for `8 (k − 1) + 1` reads.
                let (acc0, acc1) =
                    unsafe { tile2_avx512::<8>((a0.as_ptr(), a1.as_ptr(), 8), &cols, k) };
                put(p, pi, pj, acc0);
                if pj > pi {
                    put(p, pi + 1, pj, acc1);
                }
            } else {
                // SAFETY: as above.
                let acc = unsafe { tile_avx512::<8, 8>((a0.as_ptr(), 8), &cols, k) };
                put(p, pi, pj, acc);
            }
        }
        pi += if two { 2 } else { 1 };
    }
}

/// One tile of [`downdate_sym_avx512`], rows `i0..i0 + mr`, columns `j0..j0 + nr` (`mr, nr ≤
/// 8`; `i0 + 8 ≤ j0` off the diagonal, `i0 = j0` on it): `P ← P − acc` column by column
/// (`fmadd(−1, acc, P)`, the bits of [`put_sym_tile`]) on the tile's rows (on the diagonal
/// only rows `t ≤ q` of column `q`: the upper triangle), then the new values transposed in
/// registers (two rounds of two-source permutes) and stored as their mirror image, rows
/// `j0..j0 + nr` of columns `i0..i0 + mr` (on the diagonal only the strict lower triangle).
/// Edges and triangles by lane masks: no element outside them is read or written.
///
/// # Safety
/// The CPU supports AVX-512F.
#[cfg(all(feature = "std", target_arch = "x86_64", evstream_avx512))]
#[allow(clippy::incompatible_msrv)] // Rust ≥ 1.89 only: `evstream_avx512` (build.rs).
#[target_feature(enable = "avx512f")]
#[inline]
unsafe fn put_tile_avx512(
    p: &mut [f64],
    pd: usize,
    (i0, mr): (usize, usize),
    (j0, nr): (usize, usize),
    acc: &[core::arch::x86_64::__m512d; 8],
) {
    use core::arch::x86_64::*;
    let neg = _mm512_set1_pd(-1.0);
    let diag = i0 == j0;
    // `first(n)`: the lanes `0..n`.
    let first = |n: usize| ((1u32 << n) - 1) as u8;
    let rows: u8 = first(mr);
    let mut r = [_mm512_setzero_pd(); 8];
    for (q, (x, a)) in r.iter_mut().zip(acc).enumerate().take(nr) {
        let o = i0 + (j0 + q) * pd;
        let cs = &mut p[o..o + mr];
        let keep = if diag { rows & first(q + 1) } else { rows };
        // SAFETY: `cs` is `mr` elements long (bounds-checked just above) and only the lanes
        // `t < mr` are loaded or stored (masks).
        unsafe {
            *x = _mm512_fmadd_pd(neg, *a, _mm512_maskz_loadu_pd(rows, cs.as_ptr()));
            _mm512_mask_storeu_pd(cs.as_mut_ptr(), keep, *x);
        }
    }
    // r[q][t] → row t: [r0[t], …, r7[t]].
    let idx = |v: [i64; 8]| {
        // SAFETY: `v` is 8 elements long.
        unsafe { _mm512_loadu_epi64(v.as_ptr()) }
    };
    let (lo, hi) = (
        idx([0, 1, 8, 9, 4, 5, 12, 13]),
        idx([2, 3, 10, 11, 6, 7, 14, 15]),
    );
    let (fl, fh) = (
        idx([0, 1, 2, 3, 8, 9, 10, 11]),
        idx([4, 5, 6, 7, 12, 13, 14, 15]),
    );
    let t: [__m512d; 8] = core::array::from_fn(|q| {
        let (a, b) = (r[q & !1], r[q | 1]);
        if q % 2 == 0 {
            _mm512_unpacklo_pd(a, b)
        } else {
            _mm512_unpackhi_pd(a, b)
        }
    });
    // t[0] = (r0, r1) even t, t[1] = odd t, t[2], t[3] the same for (r2, r3), …
    let u = [
        _mm512_permutex2var_pd(t[0], lo, t[2]), // t = 0, 4 of r0..r3
        _mm512_permutex2var_pd(t[1], lo, t[3]), // t = 1, 5
        _mm512_permutex2var_pd(t[0], hi, t[2]), // t = 2, 6
        _mm512_permutex2var_pd(t[1], hi, t[3]), // t = 3, 7
    ];
    let v = [
        _mm512_permutex2var_pd(t[4], lo, t[6]),
        _mm512_permutex2var_pd(t[5], lo, t[7]),
        _mm512_permutex2var_pd(t[4], hi, t[6]),
        _mm512_permutex2var_pd(t[5], hi, t[7]),
    ];
    for tt in 0..8 {
        let row = if tt < 4 {
            _mm512_permutex2var_pd(u[tt], fl, v[tt])
        } else {
            _mm512_permutex2var_pd(u[tt - 4], fh, v[tt - 4])
        };
        if tt >= mr {
            break;
        }
        // Row `tt` of the tile (lanes `q < nr`) is column `i0 + tt`'s rows `j0 + q`; on the
        // diagonal only its lanes `q > tt`.
        let keep = if diag {
            first(nr) & !first(tt + 1)
        } else {
            first(nr)
        };
        let o = j0 + (i0 + tt) * pd;
        let cs = &mut p[o..o + nr];
        // SAFETY: `cs` is `nr` elements long (bounds-checked just above) and only lanes
        // `q < nr` are stored (mask).
        unsafe { _mm512_mask_storeu_pd(cs.as_mut_ptr(), keep, row) };
    }
}

/// Two 8 × 8 tiles (of [`downdate_sym_avx512`] or [`gemm_lhs_avx512`]) sharing their `B`:
/// rows of panel `a0` and of panel `a1` (columns `lda` apart, as in [`tile_avx512`]), each
/// element's fused multiply-adds in the order of `l` as in [`tile_avx512`]; element `l` of
/// column `q` of `B` is `cols[q][BS l]`.
///
/// # Safety
/// The CPU supports AVX-512F; `a0` and `a1` are valid for `lda (k − 1) + 8` reads and each
/// `cols[q]` for `BS (k − 1) + 1` reads.
#[cfg(all(feature = "std", target_arch = "x86_64", evstream_avx512))]
#[allow(clippy::incompatible_msrv)] // Rust ≥ 1.89 only: `evstream_avx512` (build.rs).
#[target_feature(enable = "avx512f")]
#[inline]
unsafe fn tile2_avx512<const BS: usize>(
    (a0, a1, lda): (*const f64, *const f64, usize),
    cols: &[*const f64; 8],
    k: usize,
) -> (
    [core::arch::x86_64::__m512d; 8],
    [core::arch::x86_64::__m512d; 8],
) {
    use core::arch::x86_64::*;
    let mut acc0 = [_mm512_setzero_pd(); 8];
    let mut acc1 = [_mm512_setzero_pd(); 8];
    for l in 0..k {
        // SAFETY: `lda l + 8 ≤ lda (k − 1) + 8` and `BS l ≤ BS (k − 1)`: inside the ranges
        // the caller guarantees.
        let (x0, x1) = unsafe {
            (
                _mm512_loadu_pd(a0.add(lda * l)),
                _mm512_loadu_pd(a1.add(lda * l)),
            )
        };
        for q in 0..8 {
            // SAFETY: as above.
            let y = unsafe { _mm512_set1_pd(*cols[q].add(BS * l)) };
            acc0[q] = _mm512_fmadd_pd(x0, y, acc0[q]);
            acc1[q] = _mm512_fmadd_pd(x1, y, acc1[q]);
        }
    }
    (acc0, acc1)
}

/// `Z ← Z L⁻ᵀ` in place for the leading `m × n` block of `z` (leading dimension `zld`),
/// given `Lᵀ` (`lt`, leading dimension `ltld`: the transpose of a lower-triangular `L`
/// with a non-zero diagonal): the triangular solve `X Lᵀ = Z`, by panels of 8 columns left
/// to right — `X_J = (Z_J − X_{<J} L_{J,<J}ᵀ)` by [`gemm_acc`], then the panel's own 8 × 8
/// triangle column by column. No `L⁻¹` is formed. The solved columns are also written to
/// `zp` in [`Lhs::Panels`]' layout (stride `8n`, at least `8 n ⌈m/8⌉`), as they are finished: the
/// products read `X_{<J}` from there (packed once, not once per panel), and `zp` leaves
/// holding `X` packed. `pack` is scratch of at least `16 n`.
///
/// Dispatched at run time to the same code compiled for AVX-512F or AVX2 (the triangle's
/// separate multiplies and subtractions and the packing; the products dispatch on their own):
/// bit-identical builds.
pub(crate) fn solve_lower_t_right(s: SolveOperands) {
    dispatch!(
        (s);
        #[cfg(evstream_avx512)] ["avx512f"] => solve_lower_t_right_avx512,
        ["avx2"] => solve_lower_t_right_avx2;
        else solve_lower_t_right_plain
    )
}

/// The operands of [`solve_lower_t_right`], written once for every build: `Z` the leading
/// `m × n` block of `z` (leading dimension `zld`), solved in place; `Lᵀ` in `lt` (leading
/// dimension `ltld`); `zp` receives the solution packed in 8-row panels (at least
/// `8 n ⌈m/8⌉`); `pack` is scratch of at least `16 n`.
#[derive(Debug)]
pub(crate) struct SolveOperands<'a> {
    /// Rows of `Z`.
    pub m: usize,
    /// Columns of `Z`, the order of `L`.
    pub n: usize,
    /// The slice holding `Z`, overwritten by `X`.
    pub z: &'a mut [f64],
    /// `Z`'s leading dimension.
    pub zld: usize,
    /// The slice holding `Lᵀ`.
    pub lt: &'a [f64],
    /// `Lᵀ`'s leading dimension.
    pub ltld: usize,
    /// `X` packed in 8-row panels (stride `8n`), written.
    pub zp: &'a mut [f64],
    /// Scratch of at least `16 n`.
    pub pack: &'a mut [f64],
}

feature_builds!(
    solve_lower_t_right_plain(s: SolveOperands<'_>);
    solve_lower_t_right_avx2 = "avx2",
);

/// [`solve_lower_t_right`] for any CPU.
#[inline(always)]
fn solve_lower_t_right_plain(s: SolveOperands) {
    let (m, n, zld, lt, ltld) = (s.m, s.n, s.zld, s.lt, s.ltld);
    solve_by_panels(s, |right, zp, j0, w| {
        solve_panel_plain(right, zp, (m, n, zld, lt, ltld), j0, w)
    });
}

/// [`solve_lower_t_right`] compiled for AVX-512F, each full panel's triangle in registers
/// ([`solve_panel_avx512`]; the same operations in the same order as the plain panel:
/// bit-identical).
#[cfg(all(feature = "std", target_arch = "x86_64", evstream_avx512))]
#[allow(clippy::incompatible_msrv)] // Rust ≥ 1.89 only: `evstream_avx512` (build.rs).
#[target_feature(enable = "avx512f")]
fn solve_lower_t_right_avx512(s: SolveOperands) {
    let (m, n, zld, lt, ltld) = (s.m, s.n, s.zld, s.lt, s.ltld);
    solve_by_panels(s, |right, zp, j0, w| {
        if w == 8 {
            // SAFETY: the CPU supports AVX-512F (this function's feature).
            unsafe { solve_panel_avx512(right, zp, (m, n, zld, lt, ltld), j0) }
        } else {
            solve_panel_plain(right, zp, (m, n, zld, lt, ltld), j0, w)
        }
    });
}

/// The solve of [`solve_lower_t_right`] by panels of 8 columns, left to right: the panel's
/// product with the solved columns (`gemm_acc`, reading them packed from `zp`), then
/// `panel(right, zp, j0, w)`: the panel's own triangle, solved in place in `right` (the
/// columns from `j0` on) and packed into `zp`.
#[inline(always)]
fn solve_by_panels(s: SolveOperands, panel: impl Fn(&mut [f64], &mut [f64], usize, usize)) {
    let SolveOperands {
        m,
        n,
        z,
        zld,
        lt,
        ltld,
        zp,
        pack,
    } = s;
    const W: usize = 8;
    for j0 in (0..n).step_by(W) {
        let w = (n - j0).min(W);
        let right = &mut z[j0 * zld..];
        gemm_acc(GemmOperands {
            m,
            n: w,
            k: j0,
            alpha: -1.0,
            a: Lhs::Panels(zp, 8 * n),
            b: lt,
            bb: Block {
                offset: j0 * ltld,
                ld: ltld,
            },
            c: right,
            cb: Block { offset: 0, ld: zld },
            pack: &mut *pack,
        });
        panel(right, zp, j0, w);
    }
}

/// One panel of [`solve_by_panels`] (columns `j0..j0 + w` of `X`, `right` from column `j0`;
/// `(m, n, zld, lt, ltld)` as in [`SolveOperands`]): column by column, `x_q −= L[j0 + q,
/// j0 + t] x_t` for `t < q` in order, then `x_q ·= 1 / L[j0 + q, j0 + q]`; then the columns
/// packed: `zp[8np + 8l + t] = X[8p + t, l]`, zero rows below `m`.
#[inline(always)]
fn solve_panel_plain(
    right: &mut [f64],
    zp: &mut [f64],
    (m, n, zld, lt, ltld): (usize, usize, usize, &[f64], usize),
    j0: usize,
    w: usize,
) {
    for q in 0..w {
        let (done, rest) = right.split_at_mut(q * zld);
        let xq = &mut rest[..m];
        // L[j0 + q, j0 + t] = Lᵀ[j0 + t, j0 + q].
        let col = &lt[(j0 + q) * ltld..];
        for t in 0..q {
            let l = col[j0 + t];
            for (x, y) in xq.iter_mut().zip(&done[t * zld..t * zld + m]) {
                *x -= l * y;
            }
        }
        let inv = 1.0 / col[j0 + q];
        for x in xq.iter_mut() {
            *x *= inv;
        }
    }
    for (p, dst) in zp[..8 * n * m.div_ceil(8)]
        .chunks_exact_mut(8 * n)
        .enumerate()
    {
        let i0 = 8 * p;
        let mr = (m - i0).min(8);
        for l in j0..j0 + w {
            let src = &right[(l - j0) * zld + i0..];
            let d8 = &mut dst[8 * l..8 * l + 8];
            if mr == 8 {
                d8.copy_from_slice(&src[..8]);
            } else {
                for (t, x) in d8.iter_mut().enumerate() {
                    *x = if t < mr { src[t] } else { 0.0 };
                }
            }
        }
    }
}

/// [`solve_panel_plain`] for a full panel (`w = 8`) with AVX-512F: by 8-row pieces, the
/// piece's eight columns loaded by mask into registers, the triangle and the scaling done
/// there (the same separate multiplies and subtractions, in the same order), then stored
/// back by mask and into `zp` (the piece of column `l` is exactly its 8 packed elements;
/// rows below `m` zero).
///
/// # Safety
/// The CPU supports AVX-512F.
#[cfg(all(feature = "std", target_arch = "x86_64", evstream_avx512))]
#[allow(clippy::incompatible_msrv)] // Rust ≥ 1.89 only: `evstream_avx512` (build.rs).
#[target_feature(enable = "avx512f")]
#[inline]
unsafe fn solve_panel_avx512(
    right: &mut [f64],
    zp: &mut [f64],
    (m, n, zld, lt, ltld): (usize, usize, usize, &[f64], usize),
    j0: usize,
) {
    use core::arch::x86_64::*;
    // L[j0 + q, j0 + t] = Lᵀ[j0 + t, j0 + q], and the eight reciprocal pivots.
    let l = |q: usize, t: usize| lt[(j0 + q) * ltld + j0 + t];
    let inv: [f64; 8] = core::array::from_fn(|q| 1.0 / l(q, q));
    for (p, dst) in zp[..8 * n * m.div_ceil(8)]
        .chunks_exact_mut(8 * n)
        .enumerate()
    {
        let i0 = 8 * p;
        let mr = (m - i0).min(8);
        let mask = ((1u32 << mr) - 1) as u8;
        let mut x = [_mm512_setzero_pd(); 8];
        for q in 0..8 {
            let c = &right[q * zld + i0..q * zld + i0 + mr];
            // SAFETY: `c` is `mr` elements long (bounds-checked just above); only its lanes
            // `t < mr` are read (mask).
            let mut v = unsafe { _mm512_maskz_loadu_pd(mask, c.as_ptr()) };
            for (t, &xt) in x.iter().enumerate().take(q) {
                v = _mm512_sub_pd(v, _mm512_mul_pd(_mm512_set1_pd(l(q, t)), xt));
            }
            x[q] = _mm512_mul_pd(v, _mm512_set1_pd(inv[q]));
        }
        for (q, &xq) in x.iter().enumerate() {
            let c = &mut right[q * zld + i0..q * zld + i0 + mr];
            let d8: &mut [f64; 8] = (&mut dst[8 * (j0 + q)..8 * (j0 + q) + 8])
                .try_into()
                .expect("8 elements");
            // SAFETY: `c` is `mr` elements long and `d8` 8 (bounds-checked just above); only
            // the lanes `t < mr` of `c` are written (mask), all 8 of `d8` (zero from `mr`).
            unsafe {
                _mm512_mask_storeu_pd(c.as_mut_ptr(), mask, xq);
                _mm512_storeu_pd(d8.as_mut_ptr(), _mm512_maskz_mov_pd(mask, xq));
            }
        }
    }
}

/// Zeroes the `rows × cols` block at `(i, j)` of a column-major matrix, one column slice at a
/// time (a `memset` each; nalgebra's `view_mut(…).fill` goes element by element through a
/// strided iterator).
pub(crate) fn zero_block(
    a: &mut DMatrix<f64>,
    (i, j): (usize, usize),
    (rows, cols): (usize, usize),
) {
    let ld = a.nrows();
    assert!(
        i + rows <= ld && j + cols <= a.ncols(),
        "zero_block: block outside the matrix"
    );
    if rows == 0 {
        return;
    }
    for col in a.as_mut_slice()[j * ld..(j + cols) * ld].chunks_exact_mut(ld) {
        col[i..i + rows].fill(0.0);
    }
}

/// Writes the `nr × nc` block `src` (column-major, leading dimension `nr`, `nc = src.len() /
/// nr`) into the symmetric matrix `p` (column-major, leading dimension `ld`) at `(r0, c0)`,
/// and its transpose at `(c0, r0)`: a row block of a covariance and its mirror image. Panics
/// if a block runs past `p`.
pub(crate) fn set_rows_and_mirror(
    p: &mut [f64],
    ld: usize,
    (r0, c0): (usize, usize),
    nr: usize,
    src: &[f64],
) {
    let nc = src.len() / nr;
    for (j, col) in src.chunks_exact(nr).enumerate() {
        let o = r0 + (c0 + j) * ld;
        p[o..o + nr].copy_from_slice(col);
    }
    transpose_into(
        nr,
        nc,
        src,
        Block { offset: 0, ld: nr },
        p,
        Block {
            offset: c0 + r0 * ld,
            ld,
        },
    );
}

/// `B = Aᵀ` for the `rows × cols` block `A` of `a` (at `ab`) into the `cols × rows` block `B`
/// of `b` (at `bb`): `B[j, i] = A[i, j]` (nalgebra's `tr_copy_from` on views goes element by
/// element through a strided iterator, one cache line of `A` per element). Panics if a block
/// runs past its slice.
pub(crate) fn transpose_into(
    rows: usize,
    cols: usize,
    a: &[f64],
    ab: Block,
    b: &mut [f64],
    bb: Block,
) {
    // By strips of 8 columns of `A`: each strip's cache lines of `A` are read 8 rows at a
    // time as its rows go by, and each row of the strip is one 8-element piece of `B`.
    if rows == 0 {
        return;
    }
    for j0 in (0..cols).step_by(8) {
        let w = (cols - j0).min(8);
        let src = |q: usize| &a[ab.offset + (j0 + q) * ab.ld..][..rows];
        if w == 8 {
            let s = [0, 1, 2, 3, 4, 5, 6, 7].map(src);
            for i in 0..rows {
                let dst: &mut [f64; 8] = (&mut b[bb.offset + i * bb.ld + j0..][..8])
                    .try_into()
                    .expect("an 8-element slice");
                *dst = [0, 1, 2, 3, 4, 5, 6, 7].map(|q| s[q][i]);
            }
        } else {
            for q in 0..w {
                for (i, &x) in src(q).iter().enumerate() {
                    b[bb.offset + i * bb.ld + j0 + q] = x;
                }
            }
        }
    }
}

/// Zeroes rows `i..i + R` of columns `j..j + cols` of a column-major matrix: one fixed-length
/// store of `R` zeros per column (no call of `memset` for a few elements).
pub(crate) fn zero_rows<const R: usize>(a: &mut DMatrix<f64>, i: usize, j: usize, cols: usize) {
    let ld = a.nrows();
    assert!(
        i + R <= ld && j + cols <= a.ncols(),
        "zero_rows: block outside the matrix"
    );
    for col in a.as_mut_slice()[j * ld..(j + cols) * ld].chunks_exact_mut(ld) {
        col[i..i + R].copy_from_slice(&[0.0; R]);
    }
}

/// Copies the strict upper triangle of the leading `n × n` block of a column-major matrix
/// (leading dimension `ld`) onto its lower triangle, `A[i, j] = A[j, i]` for `i > j`, by
/// 16 × 16 tiles (a plain column loop reads the upper triangle with stride `ld`, one cache
/// line per element).
pub(crate) fn mirror_upper(a: &mut [f64], ld: usize, n: usize) {
    const T: usize = 16;
    for j0 in (0..n).step_by(T) {
        for i0 in (j0..n).step_by(T) {
            for j in j0..(j0 + T).min(n) {
                for i in i0.max(j + 1)..(i0 + T).min(n) {
                    a[i + j * ld] = a[j + i * ld];
                }
            }
        }
    }
}

/// In-place Cholesky `A = L Lᵀ` of the leading `n × n` block of `a` (lower triangle written,
/// strict upper zeroed), left-looking by columns. A pivot at or below `tol` (relative to the
/// largest diagonal entry) is a null direction of a positive semi-definite `A`: its column
/// of `L` is set to zero (`psd`), or the factorisation fails (`!psd`, `false` returned).
///
/// With AVX2 (checked at run time) the same code is compiled for four lanes: its column
/// updates are independent multiplies and subtractions (no fused multiply-add, no reordered
/// sum), so both builds give bit-identical factors.
pub(crate) fn cholesky_in_place(a: &mut DMatrix<f64>, n: usize, tol: f64, psd: bool) -> bool {
    dispatch!(
        (a, n, tol, psd);
        #[cfg(evstream_avx512)] ["avx512f"] => cholesky_avx512,
        ["avx2"] => cholesky_avx2;
        else cholesky_plain
    )
}

/// [`cholesky_in_place`] compiled for AVX2.
#[cfg(all(feature = "std", target_arch = "x86_64"))]
#[target_feature(enable = "avx2")]
fn cholesky_avx2(a: &mut DMatrix<f64>, n: usize, tol: f64, psd: bool) -> bool {
    // The column update as a closure defined here, so it is compiled with this function's
    // features and inlined (the function item `subtract_previous_columns` passed as a value
    // went through a `Fn::call` shim compiled without AVX2, and was not inlined).
    cholesky_by_columns(a, n, tol, psd, 1, |l, right, r, j, _, n| {
        subtract_previous_columns(l, &mut right[j..n], r, j)
    })
}

/// [`cholesky_in_place`] compiled for AVX-512F: by blocks of four columns, each block's
/// update by the finished columns in 16 × 4 register tiles ([`subtract_left_avx512`]); the
/// same operations on every element, in the same order, as the other builds (no fused
/// multiply-add): bit-identical.
#[cfg(all(feature = "std", target_arch = "x86_64", evstream_avx512))]
#[allow(clippy::incompatible_msrv)] // Rust ≥ 1.89 only: `evstream_avx512` (build.rs).
#[target_feature(enable = "avx512f")]
fn cholesky_avx512(a: &mut DMatrix<f64>, n: usize, tol: f64, psd: bool) -> bool {
    // As in `cholesky_avx2`: the update as a closure, compiled with this build's features.
    cholesky_by_columns(a, n, tol, psd, 4, |left, right, rows, j0, w, n| {
        if w == 4 {
            // SAFETY: the CPU supports AVX-512F (this function's feature).
            unsafe { subtract_left_avx512::<4>(left, right, rows, j0, j0, n) }
        } else {
            for q in 0..w {
                // SAFETY: as above.
                unsafe {
                    subtract_left_avx512::<1>(left, &mut right[q * rows..], rows, j0, j0 + q, n)
                }
            }
        }
    })
}

/// Rows `jc..n` of the `W` columns `jc..jc + W` (`cols`, column `jc + q` at `cols[q · rows..]`)
/// −= `L[jc + q, k] · L[i, k]` for every finished column `k < kend` (`left`), in the order of
/// `k`, each a separate multiply and subtraction, skipped (a masked subtraction: the element's
/// bits kept) where `L[jc + q, k]` is zero — for each element exactly what the one-column loop
/// does for those `k`. Tiles of 16 rows × `W` columns stay in registers over all `k`; a
/// last, shorter tile is loaded and stored by masks.
///
/// # Safety
/// The CPU supports AVX-512F.
#[cfg(all(feature = "std", target_arch = "x86_64", evstream_avx512))]
#[allow(clippy::incompatible_msrv)] // Rust ≥ 1.89 only: `evstream_avx512` (build.rs).
#[target_feature(enable = "avx512f")]
#[inline]
unsafe fn subtract_left_avx512<const W: usize>(
    left: &[f64],
    cols: &mut [f64],
    rows: usize,
    kend: usize,
    jc: usize,
    n: usize,
) {
    use core::arch::x86_64::*;
    let mut i0 = jc;
    while i0 < n {
        let mr = (n - i0).min(16);
        let (m0, m1) = (
            ((1u32 << mr.min(8)) - 1) as u8,
            ((1u32 << mr.saturating_sub(8)) - 1) as u8,
        );
        let two = mr > 8;
        let mut a0 = [_mm512_setzero_pd(); W];
        let mut a1 = [_mm512_setzero_pd(); W];
        for q in 0..W {
            let c = &cols[q * rows + i0..q * rows + i0 + mr];
            // SAFETY: `c` holds `mr` elements (bounds-checked just above); lanes `t < mr` only
            // are read (masks).
            unsafe {
                a0[q] = _mm512_maskz_loadu_pd(m0, c.as_ptr());
                if two {
                    a1[q] = _mm512_maskz_loadu_pd(m1, c[8..].as_ptr());
                }
            }
        }
        for k in 0..kend {
            let col = &left[k * rows..(k + 1) * rows];
            let x = &col[i0..i0 + mr];
            let l: &[f64; W] = col[jc..jc + W].try_into().expect("W rows");
            // SAFETY: `x` holds `mr` elements (bounds-checked just above); lanes `t < mr`
            // only are read (masks).
            let (x0, x1) = unsafe {
                (
                    _mm512_maskz_loadu_pd(m0, x.as_ptr()),
                    if two {
                        _mm512_maskz_loadu_pd(m1, x[8..].as_ptr())
                    } else {
                        _mm512_setzero_pd()
                    },
                )
            };
            for q in 0..W {
                let lq = _mm512_set1_pd(l[q]);
                // Every lane where `L[jc + q, k] ≠ 0` (NaN included: unordered, as `!= 0.0`),
                // none where it is zero, ±0 (the one-column loop's skip).
                let keep = _mm512_cmp_pd_mask::<_CMP_NEQ_UQ>(lq, _mm512_setzero_pd());
                a0[q] = _mm512_mask_sub_pd(a0[q], keep, a0[q], _mm512_mul_pd(lq, x0));
                if two {
                    a1[q] = _mm512_mask_sub_pd(a1[q], keep, a1[q], _mm512_mul_pd(lq, x1));
                }
            }
        }
        for q in 0..W {
            let c = &mut cols[q * rows + i0..q * rows + i0 + mr];
            // SAFETY: `c` holds `mr` elements (bounds-checked just above); lanes `t < mr` only
            // are written (masks).
            unsafe {
                _mm512_mask_storeu_pd(c.as_mut_ptr(), m0, a0[q]);
                if two {
                    _mm512_mask_storeu_pd(c[8..].as_mut_ptr(), m1, a1[q]);
                }
            }
        }
        i0 += 16;
    }
}

/// [`cholesky_in_place`] for any CPU.
#[inline(always)]
pub(crate) fn cholesky_plain(a: &mut DMatrix<f64>, n: usize, tol: f64, psd: bool) -> bool {
    cholesky_by_columns(a, n, tol, psd, 1, |l, right, r, j, _, n| {
        subtract_previous_columns(l, &mut right[j..n], r, j)
    })
}

/// Column `j` (rows `j..n`, `cj`) −= `L[j, k]` · column `k` for `k < j` in order (`left`: the
/// columns before `j`, leading dimension `rows`): four columns `k` at a time with column j's
/// element held in a register (the same subtractions in the same order as one at a time, so
/// the same bits), one at a time where one of the four `L[j, k]` is zero (skipped) and for the
/// last `j mod 4`.
#[inline(always)]
fn subtract_previous_columns(left: &[f64], cj: &mut [f64], rows: usize, j: usize) {
    let n = j + cj.len();
    let mut k = 0;
    while k < j {
        let col = |q: usize| &left[(k + q) * rows + j..(k + q) * rows + n];
        if k + 4 <= j {
            let l = [0, 1, 2, 3].map(|q| left[(k + q) * rows + j]);
            if l.iter().all(|&x| x != 0.0) {
                for ((((x, y0), y1), y2), y3) in cj
                    .iter_mut()
                    .zip(col(0))
                    .zip(col(1))
                    .zip(col(2))
                    .zip(col(3))
                {
                    let mut v = *x;
                    v -= l[0] * y0;
                    v -= l[1] * y1;
                    v -= l[2] * y2;
                    v -= l[3] * y3;
                    *x = v;
                }
                k += 4;
                continue;
            }
        }
        let ljk = left[k * rows + j];
        if ljk != 0.0 {
            for (x, y) in cj.iter_mut().zip(col(0)) {
                *x -= ljk * y;
            }
        }
        k += 1;
    }
}

/// The left-looking factorisation of [`cholesky_in_place`], by blocks of `width` columns
/// `j0..j0 + w` (`w = min(width, n − j0)`): `block(left, right, rows, j0, w, n)` first
/// subtracts from the block's rows `j0..n` the finished columns `k < j0` (`left`; `right`
/// holds the block's columns from its start), then each column `j` of the block in turn −=
/// `L[j, k] ·` column `k` for the block's columns `k = j0..j` (skipped where `L[j, k]` is
/// zero) and gets its pivot, floor and scaling here (once for every build). With `width = 1`
/// it is the column-by-column factorisation. Every element `(i, j)`, `i ≥ j`, gets the
/// subtractions of `k = 0..j` in order, whatever the width, if `block` keeps that order: the
/// same factor. On failure (`false`) the contents are unspecified.
#[inline(always)]
fn cholesky_by_columns(
    a: &mut DMatrix<f64>,
    n: usize,
    tol: f64,
    psd: bool,
    width: usize,
    block: impl Fn(&[f64], &mut [f64], usize, usize, usize, usize),
) -> bool {
    let mut max_diag = 0.0f64;
    for j in 0..n {
        max_diag = max_diag.max(a[(j, j)]);
    }
    if !(max_diag > 0.0 && max_diag.is_finite()) {
        return psd && max_diag == 0.0;
    }
    let floor = tol * max_diag;
    let rows = a.nrows();
    let data = a.as_mut_slice();
    let mut j0 = 0;
    while j0 < n {
        let w = width.min(n - j0);
        let (left, right) = data.split_at_mut(j0 * rows);
        block(left, right, rows, j0, w, n);
        for j in j0..j0 + w {
            for i in 0..j {
                data[j * rows + i] = 0.0;
            }
            let (left, right) = data.split_at_mut(j * rows);
            let cj = &mut right[j..n];
            for k in j0..j {
                let ljk = left[k * rows + j];
                if ljk != 0.0 {
                    for (x, y) in cj.iter_mut().zip(&left[k * rows + j..k * rows + n]) {
                        *x -= ljk * y;
                    }
                }
            }
            let d = data[j * rows + j];
            if d.is_nan() || d <= floor {
                if !psd || d.is_nan() {
                    return false;
                }
                for x in &mut data[j * rows + j..j * rows + n] {
                    *x = 0.0;
                }
                continue;
            }
            let s = libm::sqrt(d);
            let inv = 1.0 / s;
            data[j * rows + j] = s;
            for x in &mut data[j * rows + j + 1..j * rows + n] {
                *x *= inv;
            }
        }
        j0 += w;
    }
    true
}

/// Solves `L x = b` in place (`L` the lower factor of [`cholesky_in_place`], `n × n`; a zero
/// pivot gives `x_j = 0`).
pub(crate) fn forward_solve(l: &DMatrix<f64>, n: usize, b: &mut [f64]) {
    let rows = l.nrows();
    let data = l.as_slice();
    for j in 0..n {
        let d = data[j * rows + j];
        if d == 0.0 {
            b[j] = 0.0;
            continue;
        }
        let x = b[j] / d;
        b[j] = x;
        for (bi, li) in b[j + 1..n]
            .iter_mut()
            .zip(&data[j * rows + j + 1..j * rows + n])
        {
            *bi -= li * x;
        }
    }
}

/// Solves `Lᵀ x = b` in place (after [`forward_solve`]: `A x = b`).
pub(crate) fn backward_solve(l: &DMatrix<f64>, n: usize, b: &mut [f64]) {
    let rows = l.nrows();
    let data = l.as_slice();
    for j in (0..n).rev() {
        let d = data[j * rows + j];
        if d == 0.0 {
            b[j] = 0.0;
            continue;
        }
        let dot: f64 = b[j + 1..n]
            .iter()
            .zip(&data[j * rows + j + 1..j * rows + n])
            .map(|(x, y)| x * y)
            .sum();
        b[j] = (b[j] - dot) / d;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The AVX2/FMA build of [`gemm_acc`] as a safe [`GemmFn`]: call (or list) it only
    /// after checking the CPU has AVX2 and FMA.
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    fn gemm_fma(g: GemmOperands) {
        // SAFETY: each test checks AVX2 and FMA before calling or listing this function.
        unsafe { gemm_lhs_fma(g) }
    }

    /// The AVX-512 build of [`gemm_acc`] as a safe [`GemmFn`]: call (or list) it only after
    /// checking the CPU has AVX-512F.
    #[cfg(all(feature = "std", target_arch = "x86_64", evstream_avx512))]
    fn gemm_avx512(g: GemmOperands) {
        // SAFETY: each test checks AVX-512F before calling or listing this function.
        unsafe { gemm_lhs_avx512(g) }
    }

    fn naive(m: usize, n: usize, k: usize, alpha: f64, a: &[f64], b: &[f64], c: &mut [f64]) {
        for j in 0..n {
            for i in 0..m {
                let mut s = 0.0;
                for l in 0..k {
                    s += a[i + l * m] * b[l + j * k];
                }
                c[i + j * m] += alpha * s;
            }
        }
    }

    #[test]
    fn both_products_match_the_naive_one() {
        let mut rng = crate::rng::SeededRng::new(3);
        // Every edge of the tiles: m mod 8, n mod 4 and n mod 8 (the AVX-512 build's 8- and
        // 4-column tiles) and k each zero and not, k = 0, and the sizes of the MSCKF's products (d = 195, about 80 rows, 141 clone columns).
        let mut shapes = alloc::vec![
            (1, 1, 1),
            (16, 8, 4),
            (195, 40, 81),
            (195, 80, 141),
            (8, 0, 3),
            (0, 5, 2),
            (9, 6, 0)
        ];
        for m in [1, 7, 8, 9, 15, 17] {
            for n in [1, 2, 3, 4, 5, 7, 8, 9, 12, 13, 16, 17] {
                for k in [1, 2, 5, 8, 13] {
                    shapes.push((m, n, k));
                }
            }
        }
        for (m, n, k) in shapes {
            let a: alloc::vec::Vec<f64> = (0..m * k).map(|_| rng.unit() - 0.5).collect();
            let b: alloc::vec::Vec<f64> = (0..k * n).map(|_| rng.unit() - 0.5).collect();
            let c0: alloc::vec::Vec<f64> = (0..m * n).map(|_| rng.unit()).collect();
            let mut want = c0.clone();
            naive(m, n, k, -0.7, &a, &b, &mut want);
            let blk = |ld| Block { offset: 0, ld };
            let builds: [GemmFn; 2] = [gemm_acc, gemm_lhs_plain];
            for f in builds {
                let mut got = c0.clone();
                let mut pack = alloc::vec![f64::NAN; 16 * k];
                f(GemmOperands {
                    m,
                    n,
                    k,
                    alpha: -0.7,
                    a: Lhs::Block(&a, blk(m)),
                    b: &b,
                    bb: blk(k),
                    c: &mut got,
                    cb: blk(m),
                    pack: &mut pack,
                });
                for (x, y) in got.iter().zip(&want) {
                    assert!(
                        (x - y).abs() < 1e-12 * (1.0 + y.abs()),
                        "{m}×{n}×{k}: {x} {y}"
                    );
                }
            }
        }
    }

    /// The AVX-512 and AVX2/FMA builds give the same bits (the same fused multiply-adds in
    /// the same order), on every tile edge and on blocks inside larger matrices.
    #[cfg(all(feature = "std", target_arch = "x86_64", evstream_avx512))]
    #[test]
    fn the_avx512_product_is_the_fma_one_bit_for_bit() {
        if !(std::is_x86_feature_detected!("avx512f")
            && std::is_x86_feature_detected!("avx2")
            && std::is_x86_feature_detected!("fma"))
        {
            return;
        }
        let mut rng = crate::rng::SeededRng::new(11);
        let mut shapes = alloc::vec![(285, 65, 140), (8, 277, 97), (285, 8, 64), (0, 3, 2)];
        for m in [1, 5, 8, 9, 16, 23] {
            for n in 0..=17 {
                for k in [0, 1, 3, 8, 19] {
                    shapes.push((m, n, k));
                }
            }
        }
        for (m, n, k) in shapes {
            // Blocks at an offset, leading dimensions larger than the block.
            let (lda, ldb, ldc) = (m + 3, k + 1, m + 2);
            let a: alloc::vec::Vec<f64> = (0..lda * k + 5).map(|_| rng.unit() - 0.5).collect();
            let b: alloc::vec::Vec<f64> = (0..ldb * n + 2).map(|_| rng.unit() - 0.5).collect();
            let c0: alloc::vec::Vec<f64> = (0..ldc * n + 1).map(|_| rng.unit()).collect();
            let (ab, bb, cb) = (
                Block { offset: 5, ld: lda },
                Block { offset: 2, ld: ldb },
                Block { offset: 1, ld: ldc },
            );
            let (mut x, mut y) = (c0.clone(), c0.clone());
            let mut pack = alloc::vec![f64::NAN; 16 * k];
            // The features were checked above.
            let op = |a: Lhs<'_>, c: &mut [f64], pack: &mut [f64]| {
                let (m, n, k, alpha) = (m, n, k, -0.3);
                gemm_avx512(GemmOperands {
                    m,
                    n,
                    k,
                    alpha,
                    a,
                    b: &b,
                    bb,
                    c,
                    cb,
                    pack,
                })
            };
            op(Lhs::Block(&a, ab), &mut x, &mut pack);
            gemm_fma(GemmOperands {
                m,
                n,
                k,
                alpha: -0.3,
                a: Lhs::Block(&a, ab),
                b: &b,
                bb,
                c: &mut y,
                cb,
                pack: &mut pack,
            });
            let same = x.iter().zip(&y).all(|(p, q)| p.to_bits() == q.to_bits());
            assert!(same, "{m}×{n}×{k}");
            // And with A given packed in 8-row panels (the Z solve's form).
            let mut ap = alloc::vec![f64::NAN; 8 * k * m.div_ceil(8)];
            pack_panels(&a[5..], lda, m, k, &mut ap);
            let mut z = c0.clone();
            op(Lhs::Panels(&ap, 8 * k), &mut z, &mut pack);
            let same = z.iter().zip(&y).all(|(p, q)| p.to_bits() == q.to_bits());
            assert!(same, "panels {m}×{n}×{k}");
            // And it is the product: C changed only inside the block.
            let mut want = c0.clone();
            for j in 0..n {
                for i in 0..m {
                    let dot: f64 = (0..k)
                        .map(|l| a[5 + i + l * lda] * b[2 + l + j * ldb])
                        .sum();
                    want[1 + i + j * ldc] += -0.3 * dot;
                }
            }
            for (p, q) in x.iter().zip(&want) {
                assert!(
                    (p - q).abs() < 1e-12 * (1.0 + q.abs()),
                    "{m}×{n}×{k}: {p} {q}"
                );
            }
        }
    }

    /// Packs the leading `d × k` block of `y` (leading dimension `yld`) into panels of 8 rows
    /// (the layout of [`Lhs::Panels`], what [`solve_lower_t_right`] leaves in `zp`): panel `p` (rows `8p..8p + 8`, the last padded with zero rows) at
    /// `out[8kp..]`, element `(8p + t, l)` at `out[8kp + 8l + t]`. `out` holds at least
    /// `8 k ⌈d/8⌉`.
    fn pack_panels(y: &[f64], yld: usize, d: usize, k: usize, out: &mut [f64]) {
        for (p, panel) in out[..8 * k * d.div_ceil(8)]
            .chunks_exact_mut(8 * k.max(1))
            .enumerate()
        {
            let i0 = 8 * p;
            let mr = (d - i0).min(8);
            for (l, dst) in panel.chunks_exact_mut(8).enumerate() {
                let o = i0 + l * yld;
                if mr == 8 {
                    dst.copy_from_slice(&y[o..o + 8]);
                } else {
                    for (t, x) in dst.iter_mut().enumerate() {
                        *x = if t < mr { y[o + t] } else { 0.0 };
                    }
                }
            }
        }
    }

    /// A build of [`downdate_sym`].
    type DowndateFn = fn(&mut [f64], usize, usize, &[f64], usize);
    /// A build of [`gemm_acc`].
    type GemmFn = fn(GemmOperands);

    /// The old downdate: `gemm_acc` on the upper triangle by 8-row panels, then mirrored.
    fn downdate_by_products(gemm: GemmFn, p: &mut [f64], pd: usize, d: usize, y: &[f64], k: usize) {
        let yt = DMatrix::from_column_slice(d, k, y).transpose();
        let mut pack = alloc::vec![f64::NAN; 16 * k];
        for i0 in (0..d).step_by(8) {
            gemm(GemmOperands {
                m: (d - i0).min(8),
                n: d - i0,
                k,
                alpha: -1.0,
                a: Lhs::Block(y, Block { offset: i0, ld: d }),
                b: yt.as_slice(),
                bb: Block {
                    offset: i0 * k,
                    ld: k,
                },
                c: p,
                cb: Block {
                    offset: i0 + i0 * pd,
                    ld: pd,
                },
                pack: &mut pack,
            });
        }
        mirror_upper(p, pd, d);
    }

    #[test]
    fn the_symmetric_downdate_is_the_product_on_the_upper_triangle_mirrored() {
        let mut rng = crate::rng::SeededRng::new(13);
        for (d, k) in [
            (1, 1),
            (5, 3),
            (8, 8),
            (9, 1),
            (16, 7),
            (17, 12),
            (23, 30),
            (285, 65),
            (4, 0),
            (0, 3),
        ] {
            let pd = d + 3;
            let y: alloc::vec::Vec<f64> = (0..d * k).map(|_| rng.unit() - 0.5).collect();
            // An asymmetric P with padding rows: the lower triangle must become the upper's
            // copy, the padding stay.
            let p0: alloc::vec::Vec<f64> = (0..pd * d + 2).map(|_| rng.unit()).collect();
            let mut yp = alloc::vec![f64::NAN; 8 * k * usize::div_ceil(d, 8)];
            pack_panels(&y, d, d, k, &mut yp);
            let mut builds: alloc::vec::Vec<(&str, DowndateFn, GemmFn)> = alloc::vec![
                ("dispatched", downdate_sym, gemm_acc),
                ("plain", downdate_sym_plain, gemm_lhs_plain)
            ];
            #[cfg(all(feature = "std", target_arch = "x86_64"))]
            {
                fn fma_d(p: &mut [f64], pd: usize, d: usize, yp: &[f64], k: usize) {
                    // SAFETY: only pushed when the CPU has AVX2 and FMA (checked below).
                    unsafe { downdate_sym_fma(p, pd, d, yp, k) }
                }
                #[cfg(evstream_avx512)]
                fn avx512_d(p: &mut [f64], pd: usize, d: usize, yp: &[f64], k: usize) {
                    // SAFETY: only pushed when the CPU has AVX-512F (checked below).
                    unsafe { downdate_sym_avx512(p, pd, d, yp, k) }
                }
                if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
                    builds.push(("fma", fma_d, gemm_fma));
                }
                #[cfg(evstream_avx512)]
                if std::is_x86_feature_detected!("avx512f") {
                    builds.push(("avx512", avx512_d, gemm_avx512));
                }
            }
            for (name, down, gemm) in builds {
                let mut got = p0.clone();
                down(&mut got, pd, d, &yp, k);
                let mut want = p0.clone();
                downdate_by_products(gemm, &mut want, pd, d, &y, k);
                let same = got
                    .iter()
                    .zip(&want)
                    .all(|(a, b)| a.to_bits() == b.to_bits());
                assert!(same, "{name} {d}×{k}");
                for j in 0..d {
                    for i in 0..pd {
                        let g = got[i + j * pd];
                        if i >= d {
                            assert_eq!(g, p0[i + j * pd], "{name} padding ({i}, {j})");
                            continue;
                        }
                        let (a, b) = (i.min(j), i.max(j));
                        let dot: f64 = (0..k).map(|l| y[a + l * d] * y[b + l * d]).sum();
                        let w = p0[a + b * pd] - dot;
                        assert!((g - w).abs() < 1e-12 * (1.0 + w.abs()), "{name} {d}×{k}");
                    }
                }
                assert_eq!(got[pd * d..], p0[pd * d..], "{name}");
            }
        }
    }

    #[test]
    fn transpose_into_writes_the_transposed_block_only() {
        for (rows, cols) in [
            (3, 5),
            (1, 1),
            (15, 40),
            (0, 4),
            (4, 0),
            (6, 13),
            (9, 8),
            (1, 17),
        ] {
            let (lda, ldb) = (rows + 2, cols + 3);
            let a: alloc::vec::Vec<f64> = (0..lda * cols + 3).map(|x| x as f64).collect();
            let b0: alloc::vec::Vec<f64> = (0..ldb * rows + 5).map(|x| -(x as f64)).collect();
            let mut b = b0.clone();
            let (ab, bb) = (Block { offset: 3, ld: lda }, Block { offset: 2, ld: ldb });
            transpose_into(rows, cols, &a, ab, &mut b, bb);
            let mut want = b0.clone();
            for i in 0..rows {
                for q in 0..cols {
                    want[2 + q + i * ldb] = a[3 + i + q * lda];
                }
            }
            assert_eq!(b, want, "{rows}×{cols}");
        }
    }

    #[test]
    fn set_rows_and_mirror_writes_the_block_and_its_transpose_only() {
        // Rows 2..4 of a 7 × 7 matrix over columns 1..6 (`(r0, c0) = (2, 1)`, a block left of
        // and past the diagonal), and rows 0..3 over columns 3..7 (`(0, 3)`).
        for ((r0, c0), nr, nc) in [((2, 1), 2, 5), ((0, 3), 3, 4), ((4, 0), 3, 7)] {
            let n = 7;
            let p0: Vec<f64> = (0..n * n).map(|k| -(k as f64) - 1.0).collect();
            let src: Vec<f64> = (0..nr * nc).map(|k| k as f64 + 0.5).collect();
            let mut p = p0.clone();
            set_rows_and_mirror(&mut p, n, (r0, c0), nr, &src);
            let mut want = p0.clone();
            for j in 0..nc {
                for i in 0..nr {
                    want[(r0 + i) + (c0 + j) * n] = src[i + j * nr];
                }
            }
            for j in 0..nc {
                for i in 0..nr {
                    want[(c0 + j) + (r0 + i) * n] = src[i + j * nr];
                }
            }
            assert_eq!(p, want, "{r0} {c0} {nr}×{nc}");
        }
    }

    #[test]
    fn zero_block_and_zero_rows_zero_exactly_the_block() {
        for (nr, nc, i, j, rows, cols) in [
            (7, 5, 2, 1, 3, 4),
            (7, 5, 0, 0, 7, 5),
            (4, 3, 4, 3, 0, 0),
            (4, 3, 1, 2, 0, 1),
            (1, 1, 0, 0, 1, 1),
        ] {
            let a0 = DMatrix::from_fn(nr, nc, |r, c| (1 + r + 10 * c) as f64);
            let mut a = a0.clone();
            zero_block(&mut a, (i, j), (rows, cols));
            if rows == 3 {
                let mut b = a0.clone();
                zero_rows::<3>(&mut b, i, j, cols);
                assert_eq!(b, a);
            }
            for c in 0..nc {
                for r in 0..nr {
                    let inside = (i..i + rows).contains(&r) && (j..j + cols).contains(&c);
                    assert_eq!(a[(r, c)], if inside { 0.0 } else { a0[(r, c)] });
                }
            }
        }
    }

    #[test]
    fn blocks_address_submatrices() {
        // A 2 × 2 block at (1, 1) of a 4 × 3 matrix times the identity, into a 3 × 3 at (1, 0).
        let a: alloc::vec::Vec<f64> = (0..12).map(f64::from).collect();
        let id = [1.0, 0.0, 0.0, 1.0];
        let mut c = [0.0; 9];
        gemm_acc(GemmOperands {
            m: 2,
            n: 2,
            k: 2,
            alpha: 1.0,
            a: Lhs::Block(&a, Block { offset: 5, ld: 4 }),
            b: &id,
            bb: Block { offset: 0, ld: 2 },
            c: &mut c,
            cb: Block { offset: 1, ld: 3 },
            pack: &mut [0.0; 32],
        });
        assert_eq!(c, [0.0, 5.0, 6.0, 0.0, 9.0, 10.0, 0.0, 0.0, 0.0]);
    }

    #[test]
    fn the_right_triangular_solve_is_z_times_the_inverse_transpose() {
        let mut rng = crate::rng::SeededRng::new(7);
        // Column counts across the 8-column panel edges, row counts across the kernel's.
        for (m, n) in [
            (1, 1),
            (5, 3),
            (9, 8),
            (17, 9),
            (30, 16),
            (285, 65),
            (3, 0),
            (0, 4),
        ] {
            let l = DMatrix::from_fn(n, n, |i, j| {
                if i > j {
                    rng.unit() - 0.5
                } else if i == j {
                    1.0 + rng.unit()
                } else {
                    0.0
                }
            });
            let z0 = DMatrix::from_fn(m, n, |_, _| rng.unit() - 0.5);
            let want = &z0 * l.transpose().try_inverse().unwrap();
            // Padding rows and columns in both (`ld` larger than the block) stay untouched.
            let (zld, ltld) = (m + 3, n + 2);
            let mut z = alloc::vec![7.0; zld * (n + 1)];
            let mut lt = alloc::vec![f64::NAN; ltld * n];
            for j in 0..n {
                for i in 0..m {
                    z[i + j * zld] = z0[(i, j)];
                }
                for i in 0..=j {
                    lt[i + j * ltld] = l[(j, i)];
                }
            }
            let mut pack = alloc::vec![f64::NAN; 16 * n.max(1)];
            let mut zp = alloc::vec![f64::NAN; 8 * n * usize::div_ceil(m, 8) + 3];
            let zin = z.clone();
            solve_lower_t_right(SolveOperands {
                m,
                n,
                z: &mut z,
                zld,
                lt: &lt,
                ltld,
                zp: &mut zp,
                pack: &mut pack,
            });
            // The dispatched build is the plain one's bits.
            let (mut z2, mut zp2) = (zin, alloc::vec![f64::NAN; zp.len()]);
            solve_lower_t_right_plain(SolveOperands {
                m,
                n,
                z: &mut z2,
                zld,
                lt: &lt,
                ltld,
                zp: &mut zp2,
                pack: &mut pack,
            });
            let same = z.iter().zip(&z2).all(|(a, b)| a.to_bits() == b.to_bits());
            assert!(same && zp.iter().zip(&zp2).all(|(a, b)| a.to_bits() == b.to_bits()));
            // `zp` holds the solution packed, bit for bit; past its size it is untouched.
            let mut want_zp = alloc::vec![f64::NAN; 8 * n * usize::div_ceil(m, 8) + 3];
            pack_panels(&z, zld, m, n, &mut want_zp);
            let same = zp
                .iter()
                .zip(&want_zp)
                .all(|(a, b)| a.to_bits() == b.to_bits());
            assert!(same, "{m}×{n}: packed");
            for j in 0..n + 1 {
                for i in 0..zld {
                    let got = z[i + j * zld];
                    if i < m && j < n {
                        let y = want[(i, j)];
                        assert!(
                            (got - y).abs() < 1e-11 * (1.0 + y.abs()),
                            "{m}×{n}: {got} {y}"
                        );
                    } else {
                        assert_eq!(got, 7.0, "{m}×{n} ({i}, {j})");
                    }
                }
            }
        }
    }

    #[test]
    fn mirror_upper_makes_the_block_symmetric() {
        for (n, ld) in [(0, 1), (1, 1), (5, 7), (16, 16), (17, 20), (40, 41)] {
            let a0: alloc::vec::Vec<f64> = (0..ld * n.max(1)).map(|x| x as f64).collect();
            let mut a = a0.clone();
            mirror_upper(&mut a, ld, n);
            for j in 0..n {
                for i in 0..ld {
                    let want = if i > j && i < n {
                        a0[j + i * ld]
                    } else {
                        a0[i + j * ld]
                    };
                    assert_eq!(a[i + j * ld], want, "{n} {ld} ({i}, {j})");
                }
            }
        }
    }

    /// The column-by-column factorisation before the four-column update (one `L[j, k]` at a
    /// time), on the same skeleton (pivots, semi-definite case, scaling).
    fn cholesky_one_column_at_a_time(a: &mut DMatrix<f64>, n: usize, tol: f64, psd: bool) -> bool {
        cholesky_by_columns(a, n, tol, psd, 1, |left, right, rows, j, _, n| {
            let cj = &mut right[j..n];
            for k in 0..j {
                let ljk = left[k * rows + j];
                if ljk == 0.0 {
                    continue;
                }
                for (x, y) in cj.iter_mut().zip(&left[k * rows + j..k * rows + n]) {
                    *x -= ljk * y;
                }
            }
        })
    }

    #[test]
    fn the_four_column_cholesky_is_the_one_column_one_bit_for_bit() {
        let mut rng = crate::rng::SeededRng::new(17);
        // Definite (n across the 4-column groups, a leading dimension above n), and
        // semi-definite of rank n − 3: zero columns of L, so zero `L[j, k]` inside groups.
        for (n, rank, pad) in [
            (1, 1, 0),
            (4, 4, 1),
            (5, 5, 0),
            (9, 9, 2),
            (30, 30, 3),
            (80, 80, 0),
            (12, 9, 1),
            (41, 38, 0),
            // Across the AVX-512 build's 16-row tiles and 4-column blocks, and the batch's
            // sizes.
            (16, 16, 0),
            (17, 17, 1),
            (33, 33, 0),
            (66, 60, 2),
            (140, 140, 1),
        ] {
            let g = DMatrix::from_fn(n, rank, |_, _| rng.unit() - 0.5);
            let mut a = DMatrix::from_element(n + pad, n + pad, 3.0);
            a.view_mut((0, 0), (n, n)).copy_from(&(&g * g.transpose()));
            if rank == n {
                for i in 0..n {
                    a[(i, i)] += 0.1;
                }
            }
            let (mut x, mut y) = (a.clone(), a.clone());
            let ok_x = cholesky_in_place(&mut x, n, 1e-12, true);
            let ok_y = cholesky_one_column_at_a_time(&mut y, n, 1e-12, true);
            assert_eq!(ok_x, ok_y, "{n} {rank}");
            let same = x
                .iter()
                .zip(y.iter())
                .all(|(p, q)| p.to_bits() == q.to_bits());
            assert!(same, "{n} {rank}");
            if rank < n {
                let zero_cols = (0..n).filter(|&j| x[(j, j)] == 0.0).count();
                assert!(zero_cols > 0, "{n} {rank}: no zero column exercised");
            }
        }
    }

    #[test]
    fn both_cholesky_builds_agree_bit_for_bit() {
        let mut rng = crate::rng::SeededRng::new(5);
        for n in [1usize, 3, 8, 17, 33, 80] {
            let g = DMatrix::from_fn(n, n + 2, |_, _| rng.unit() - 0.5);
            let mut a = &g * g.transpose();
            for i in 0..n {
                a[(i, i)] += 0.1;
            }
            let want = a.clone();
            let (mut x, mut y) = (a.clone(), a);
            assert!(cholesky_in_place(&mut x, n, 1e-14, false));
            assert!(cholesky_plain(&mut y, n, 1e-14, false));
            assert_eq!(x, y, "{n}");
            // The dispatched build is the AVX-512 one where the CPU has it: AVX2 as well.
            #[cfg(all(feature = "std", target_arch = "x86_64"))]
            if std::is_x86_feature_detected!("avx2") {
                let mut z = want.clone();
                // SAFETY: the CPU has AVX2 (checked just above).
                assert!(unsafe { cholesky_avx2(&mut z, n, 1e-14, false) });
                assert_eq!(z, y, "avx2 {n}");
            }
            let back = &x * x.transpose();
            for (p, q) in back.iter().zip(want.iter()) {
                assert!((p - q).abs() < 1e-10 * (1.0 + q.abs()), "{n}: {p} {q}");
            }
        }
    }
}
