//! Copy-on-write per-particle storage for FastSLAM-style maps (paper 001 §2.2.3: "a compact
//! tree representation can be used to store updates"), without allocation after construction.
//!
//! Each of `owners` particles holds `slots` values of `T` (its landmark estimates), stored in
//! chunks of `K` slots. A particle's map is a row of chunk indices into one shared pool, and a
//! chunk carries a reference count. Resampling copies **rows of indices** (and adjusts counts),
//! never values: a particle drawn three times shares every chunk with its copies. Writing a slot
//! ([`CowSlots::get_mut`]) copies the chunk first if another particle still shares it, so no
//! other particle sees the change — the idea of [`fastslam::map`](crate::estimate::fastslam::map)
//! (persistent trie behind `Arc`s), flattened to one level and backed by a fixed pool: at most
//! `owners · chunks_per_owner` chunks are referenced at once, so a pool of one more than that
//! never runs out and nothing is allocated per update.

use alloc::vec;
use alloc::vec::Vec;

/// The store; see the [module docs](self).
#[derive(Clone, Debug)]
pub struct CowSlots<T: Copy, const K: usize> {
    chunks: Vec<[T; K]>,
    refs: Vec<u32>,
    free: Vec<u32>,
    table: Vec<u32>,
    spare: Vec<u32>,
    per_owner: usize,
    owners: usize,
    empty: T,
    copies: u64,
}

impl<T: Copy, const K: usize> CowSlots<T, K> {
    /// `owners` maps of `slots` values each, all `empty` (sharing one chunk).
    pub fn new(owners: usize, slots: usize, empty: T) -> Self {
        let per_owner = slots.div_ceil(K).max(1);
        let pool = owners * per_owner + 1;
        let mut s = CowSlots {
            chunks: vec![[empty; K]; pool],
            refs: vec![0; pool],
            free: Vec::with_capacity(pool),
            table: vec![0; owners * per_owner],
            spare: vec![0; owners * per_owner],
            per_owner,
            owners,
            empty,
            copies: 0,
        };
        s.clear();
        s
    }

    /// Every map back to all-empty (one shared chunk).
    pub fn clear(&mut self) {
        self.chunks[0] = [self.empty; K];
        self.refs.iter_mut().for_each(|r| *r = 0);
        self.refs[0] = self.table.len() as u32;
        self.table.iter_mut().for_each(|c| *c = 0);
        self.free.clear();
        self.free.extend((1..self.chunks.len() as u32).rev());
    }

    /// Slots per map.
    pub fn slots(&self) -> usize {
        self.per_owner * K
    }

    /// Slot `slot` of particle `owner`.
    #[inline]
    pub fn get(&self, owner: usize, slot: usize) -> &T {
        let c = self.table[owner * self.per_owner + slot / K];
        &self.chunks[c as usize][slot % K]
    }

    /// Slot `slot` of particle `owner`, for writing: its chunk is copied first if another
    /// particle shares it.
    #[inline]
    pub fn get_mut(&mut self, owner: usize, slot: usize) -> &mut T {
        let at = owner * self.per_owner + slot / K;
        let mut c = self.table[at] as usize;
        if self.refs[c] > 1 {
            // Cannot fail: at most `table.len()` chunks are referenced, the pool has one more.
            let n = self.free.pop().expect("pool sized for every reference") as usize;
            self.chunks[n] = self.chunks[c];
            self.refs[c] -= 1;
            self.refs[n] = 1;
            self.table[at] = n as u32;
            self.copies += 1;
            c = n;
        }
        &mut self.chunks[c][slot % K]
    }

    /// After resampling: particle `k`'s map becomes a copy of particle `parents[k]`'s (shared
    /// chunks, no value copied).
    pub fn resample(&mut self, parents: &[usize]) {
        let w = self.per_owner;
        for (k, &p) in parents.iter().enumerate().take(self.owners) {
            self.spare[k * w..(k + 1) * w].copy_from_slice(&self.table[p * w..(p + 1) * w]);
        }
        for &c in &self.spare {
            self.refs[c as usize] += 1;
        }
        for &c in &self.table {
            let r = &mut self.refs[c as usize];
            *r -= 1;
            if *r == 0 {
                self.free.push(c);
            }
        }
        core::mem::swap(&mut self.table, &mut self.spare);
    }

    /// Chunk copies made by writes to shared chunks so far.
    pub fn copies(&self) -> u64 {
        self.copies
    }

    /// Distinct chunks referenced now (memory in use: this × `K` values).
    pub fn chunks_in_use(&self) -> usize {
        self.chunks.len() - self.free.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_are_private_and_resampling_copies_no_values() {
        let mut s: CowSlots<u32, 4> = CowSlots::new(3, 10, 0);
        assert_eq!(s.slots(), 12);
        assert_eq!(s.chunks_in_use(), 1);
        *s.get_mut(0, 5) = 7;
        assert_eq!((*s.get(0, 5), *s.get(1, 5)), (7, 0));
        assert_eq!(s.copies(), 1);
        // Particle 0 drawn three times: its chunks shared, nothing copied.
        s.resample(&[0, 0, 0]);
        assert_eq!(s.copies(), 1);
        assert!((0..3).all(|k| *s.get(k, 5) == 7));
        assert_eq!(s.chunks_in_use(), 2, "one written chunk, one empty chunk");
        // A write after resampling copies one chunk, for that particle only.
        *s.get_mut(2, 6) = 9;
        assert_eq!(s.copies(), 2);
        assert_eq!((*s.get(2, 6), *s.get(1, 6), *s.get(2, 5)), (9, 0, 7));
        // Writing an unshared chunk copies nothing.
        *s.get_mut(2, 7) = 1;
        assert_eq!(s.copies(), 2);
        // Many resamplings and writes never exhaust the pool.
        for r in 0..200usize {
            s.resample(&[r % 3, (r / 3) % 3, 1]);
            for k in 0..3 {
                *s.get_mut(k, (r * 7 + k) % 12) += 1;
            }
        }
        assert!(s.chunks_in_use() <= 3 * 3 + 1);
        s.clear();
        assert_eq!(s.chunks_in_use(), 1);
        assert!((0..12).all(|i| *s.get(1, i) == 0));
    }
}
