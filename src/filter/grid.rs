//! [`Bordered`]: a per-pixel map with a one-pixel frame around the sensor, so that a 3×3
//! neighbourhood lookup needs no edge tests — the frame holds a value that never supports.

use alloc::vec;
use alloc::vec::Vec;

use crate::event::SensorSize;

/// A `(width + 2) × (height + 2)` row-major map over a sensor; pixel `(x, y)` lives at
/// `(y + 1) · stride + x + 1`.
#[derive(Clone, Debug)]
pub(crate) struct Bordered<T> {
    sensor: SensorSize,
    stride: usize,
    cells: Vec<T>,
}

impl<T: Copy> Bordered<T> {
    /// A map holding `inner` on every pixel and `border` on the frame.
    pub(crate) fn new(sensor: SensorSize, inner: T, border: T) -> Self {
        let stride = usize::from(sensor.width()) + 2;
        let rows = usize::from(sensor.height()) + 2;
        let mut map = Bordered {
            sensor,
            stride,
            cells: vec![border; stride * rows],
        };
        map.fill(inner, border);
        map
    }

    /// Sets every pixel to `inner` and the frame to `border`.
    pub(crate) fn fill(&mut self, inner: T, border: T) {
        let stride = self.stride;
        let rows = self.cells.len() / stride;
        for (r, row) in self.cells.chunks_exact_mut(stride).enumerate() {
            if r == 0 || r + 1 == rows {
                row.fill(border);
            } else {
                row.fill(inner);
                row[0] = border;
                row[stride - 1] = border;
            }
        }
    }

    /// Index of pixel `(x, y)`, or `None` if it is not on the sensor. Every index returned has
    /// its eight neighbours inside the map: the smallest neighbour index is
    /// `y · stride + x ≥ 0`, the largest `(y + 2) · stride + x + 2 < (height + 2) · stride`.
    #[inline(always)]
    pub(crate) fn index(&self, x: u16, y: u16) -> Option<usize> {
        if x < self.sensor.width() && y < self.sensor.height() {
            Some((usize::from(y) + 1) * self.stride + usize::from(x) + 1)
        } else {
            None
        }
    }

    /// The 3×3 block around index `c` (from [`index`](Self::index)) as three rows of three.
    #[inline(always)]
    pub(crate) fn block(&self, c: usize) -> [[T; 3]; 3] {
        let s = self.stride;
        // One bounds check for the whole block; it never fails for an index from `index` (a
        // bad index panics here rather than reading out of bounds).
        let b = &self.cells[c - s - 1..c + s + 2];
        debug_assert_eq!(b.len(), 2 * s + 3);
        // SAFETY: `b` is `cells[c − s − 1 .. c + s + 2]`, so `b.len() == 2s + 3` and every
        // offset read here, at most `2s + 2`, is in bounds. (Checked reads cost the filters a
        // bounds test per neighbour that the compiler cannot remove.) Exercised on sensors from
        // 1×1 up by `frame_surrounds_the_pixels_and_blocks_stay_inside`.
        let at = |i: usize| unsafe { *b.get_unchecked(i) };
        [
            [at(0), at(1), at(2)],
            [at(s), at(s + 1), at(s + 2)],
            [at(2 * s), at(2 * s + 1), at(2 * s + 2)],
        ]
    }

    /// The cell at index `c`, mutably.
    #[inline(always)]
    pub(crate) fn get_mut(&mut self, c: usize) -> &mut T {
        &mut self.cells[c]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_surrounds_the_pixels_and_blocks_stay_inside() {
        for (w, h) in [(1u16, 1u16), (1, 4), (5, 1), (3, 2)] {
            let sensor = SensorSize::new(w, h).unwrap();
            let map = Bordered::new(sensor, 1u8, 0u8);
            assert_eq!(map.index(w, 0), None);
            assert_eq!(map.index(0, h), None);
            let mut inner = 0;
            for y in 0..h {
                for x in 0..w {
                    let c = map.index(x, y).unwrap();
                    let block = map.block(c);
                    assert_eq!(block[1][1], 1u8);
                    inner += 1;
                    // Neighbours are on the sensor exactly where the block holds 1.
                    for (dy, row) in block.iter().enumerate() {
                        for (dx, &v) in row.iter().enumerate() {
                            let nx = i32::from(x) + dx as i32 - 1;
                            let ny = i32::from(y) + dy as i32 - 1;
                            let on =
                                (0..i32::from(w)).contains(&nx) && (0..i32::from(h)).contains(&ny);
                            assert_eq!(v == 1, on, "{w}x{h} ({x},{y}) d=({dx},{dy})");
                        }
                    }
                }
            }
            assert_eq!(inner, sensor.pixel_count());
        }
    }
}
