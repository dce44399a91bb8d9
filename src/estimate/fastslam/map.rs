//! A particle's landmark map, shared copy-on-write between particles.
//!
//! FastSLAM resamples by copying particles, and a particle carries a whole map. Copying maps
//! would cost `O(N·K)` per resampling (N particles, K landmarks); Montemerlo et al. store the
//! map in a balanced tree whose nodes particles share, so that a copy is a pointer and an update
//! copies only the path to the changed landmark (`O(log K)`). [`LandmarkMap`] is such a
//! structure: a persistent radix trie indexed by landmark id, 8 children per node, nodes held
//! in [`Arc`]s. Cloning a map clones the root pointer; [`LandmarkMap::get_mut`] and
//! [`LandmarkMap::insert`] copy the nodes on the path that another map still shares
//! (`Arc::make_mut`) and mutate unshared nodes in place. The filter updates a particle's map
//! one leaf at a time (the crate-internal `leaf_mut`), so that a step's observations of the
//! eight landmarks of a leaf copy and reach its path once.

use alloc::sync::Arc;

use super::landmark::Landmark;

const BITS: u32 = 3;
const WIDTH: usize = 1 << BITS;
const MASK: u32 = (WIDTH as u32) - 1;

// Nodes live behind `Arc`s, one allocation each; the few inner nodes carrying the leaf's size
// cost less than an extra indirection on every lookup would.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug)]
enum Node {
    Leaf([Option<Landmark>; WIDTH]),
    Inner([Option<Arc<Node>>; WIDTH]),
}

impl Node {
    fn empty(leaf: bool) -> Node {
        if leaf {
            Node::Leaf([None; WIDTH])
        } else {
            Node::Inner([const { None }; WIDTH])
        }
    }
}

/// A persistent map from landmark id to [`Landmark`]; see the [module docs](self).
#[derive(Clone, Debug, Default)]
pub struct LandmarkMap {
    root: Option<Arc<Node>>,
    /// Inner levels above the leaves: ids below `WIDTH^(levels + 1)` fit.
    levels: u32,
    len: usize,
}

#[inline]
fn slot(id: u32, level: u32) -> usize {
    ((id >> (BITS * level)) & MASK) as usize
}

impl LandmarkMap {
    /// An empty map.
    pub fn new() -> Self {
        Self::default()
    }

    /// Landmarks held.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether no landmark is held.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    fn capacity_levels(id: u32) -> u32 {
        let mut levels = 0;
        while levels < 10 && (id >> (BITS * (levels + 1))) != 0 {
            levels += 1;
        }
        levels
    }

    /// The landmark with `id`, if mapped.
    #[inline]
    pub fn get(&self, id: u32) -> Option<&Landmark> {
        if Self::capacity_levels(id) > self.levels {
            return None;
        }
        let mut node = self.root.as_deref()?;
        let mut level = self.levels;
        loop {
            match node {
                Node::Inner(children) => {
                    node = children[slot(id, level)].as_deref()?;
                    level -= 1;
                }
                Node::Leaf(items) => return items[slot(id, 0)].as_ref(),
            }
        }
    }

    /// The landmark with `id` for updating, if mapped. Nodes on its path that other maps share
    /// are copied first, so no other map sees the change.
    #[inline]
    pub fn get_mut(&mut self, id: u32) -> Option<&mut Landmark> {
        self.get(id)?;
        self.unshare_leaf(id)?[slot(id, 0)].as_mut()
    }

    /// The leaf on `id`'s path, every node on the way copied if another map shares it. Callers
    /// check first that the path exists (a miss must copy nothing).
    #[inline]
    fn unshare_leaf(&mut self, id: u32) -> Option<&mut [Option<Landmark>; WIDTH]> {
        let mut node = Arc::make_mut(self.root.as_mut()?);
        let mut level = self.levels;
        loop {
            match node {
                Node::Inner(children) => {
                    node = Arc::make_mut(children[slot(id, level)].as_mut()?);
                    level -= 1;
                }
                Node::Leaf(items) => return Some(items),
            }
        }
    }

    /// The ids that share a leaf with `id` (and so can be updated through one
    /// [`leaf_mut`](Self::leaf_mut)) have the same key.
    #[inline]
    pub(crate) fn leaf_key(id: u32) -> u32 {
        id >> BITS
    }

    /// The slot of `id` in its leaf.
    #[inline]
    pub(crate) fn leaf_slot(id: u32) -> usize {
        slot(id, 0)
    }

    /// The leaf holding `id`'s slot, for updating the landmarks in it, if the leaf exists (its
    /// slots are `None` where no landmark is mapped; index them by
    /// [`leaf_slot`](Self::leaf_slot)). Copies the shared nodes on its path like
    /// [`get_mut`](Self::get_mut) — once for all the landmarks of the leaf. Mapped landmarks
    /// must be added with [`insert`](Self::insert), which keeps the count.
    #[inline]
    pub(crate) fn leaf_mut(&mut self, id: u32) -> Option<&mut [Option<Landmark>; WIDTH]> {
        if Self::capacity_levels(id) > self.levels {
            return None;
        }
        // A miss copies nothing.
        let mut node = self.root.as_deref()?;
        let mut level = self.levels;
        while let Node::Inner(children) = node {
            node = children[slot(id, level)].as_deref()?;
            level -= 1;
        }
        self.unshare_leaf(id)
    }

    /// Sets the landmark with `id`, returning the previous one. Copies shared nodes on the path
    /// like [`get_mut`](Self::get_mut); grows the trie when `id` does not fit yet.
    pub fn insert(&mut self, id: u32, landmark: Landmark) -> Option<Landmark> {
        let need = Self::capacity_levels(id);
        if self.root.is_none() {
            self.levels = need;
        }
        while self.levels < need {
            let mut top = [const { None }; WIDTH];
            top[0] = self.root.take();
            self.root = Some(Arc::new(Node::Inner(top)));
            self.levels += 1;
        }
        let levels = self.levels;
        let root = self
            .root
            .get_or_insert_with(|| Arc::new(Node::empty(levels == 0)));
        let mut node = Arc::make_mut(root);
        let mut level = levels;
        let old = loop {
            match node {
                Node::Inner(children) => {
                    let child = children[slot(id, level)]
                        .get_or_insert_with(|| Arc::new(Node::empty(level == 1)));
                    node = Arc::make_mut(child);
                    level -= 1;
                }
                Node::Leaf(items) => break items[slot(id, 0)].replace(landmark),
            }
        };
        if old.is_none() {
            self.len += 1;
        }
        old
    }

    /// All landmarks, by increasing id.
    pub fn iter(&self) -> impl Iterator<Item = (u32, &Landmark)> + '_ {
        let mut stack: alloc::vec::Vec<(&Node, u32, u32)> = alloc::vec::Vec::new();
        if let Some(root) = self.root.as_deref() {
            stack.push((root, 0, self.levels));
        }
        let mut leaf: Option<(&[Option<Landmark>; WIDTH], u32, usize)> = None;
        core::iter::from_fn(move || {
            loop {
                if let Some((items, base, i)) = leaf.as_mut() {
                    while *i < WIDTH {
                        let k = *i;
                        *i += 1;
                        if let Some(lm) = items[k].as_ref() {
                            return Some((*base + k as u32, lm));
                        }
                    }
                    leaf = None;
                }
                let (node, base, level) = stack.pop()?;
                match node {
                    Node::Leaf(items) => leaf = Some((items, base, 0)),
                    Node::Inner(children) => {
                        for (k, c) in children.iter().enumerate().rev() {
                            if let Some(c) = c.as_deref() {
                                stack.push((c, base | ((k as u32) << (BITS * level)), level - 1));
                            }
                        }
                    }
                }
            }
        })
    }

    /// Nodes of this map's trie that `other` holds too (the same allocation): how much of the
    /// storage two particles share.
    pub fn shared_nodes_with(&self, other: &LandmarkMap) -> usize {
        fn walk(a: &Arc<Node>, b: &Arc<Node>) -> usize {
            if Arc::ptr_eq(a, b) {
                return count(a);
            }
            match (a.as_ref(), b.as_ref()) {
                (Node::Inner(x), Node::Inner(y)) => x
                    .iter()
                    .zip(y)
                    .map(|(p, q)| match (p, q) {
                        (Some(p), Some(q)) => walk(p, q),
                        _ => 0,
                    })
                    .sum(),
                _ => 0,
            }
        }
        match (&self.root, &other.root) {
            (Some(a), Some(b)) if self.levels == other.levels => walk(a, b),
            _ => 0,
        }
    }

    /// Nodes in this map's trie.
    pub fn node_count(&self) -> usize {
        self.root.as_deref().map_or(0, count)
    }
}

fn count(node: &Node) -> usize {
    match node {
        Node::Leaf(_) => 1,
        Node::Inner(c) => 1 + c.iter().flatten().map(|n| count(n)).sum::<usize>(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix2, Vector2};

    fn lm(v: f64) -> Landmark {
        Landmark {
            mean: Vector2::new(v, -v),
            cov: Matrix2::identity() * (1.0 + v.abs()),
        }
    }

    #[test]
    fn behaves_like_a_vector_of_options() {
        let mut map = LandmarkMap::new();
        let mut model: alloc::vec::Vec<Option<Landmark>> = alloc::vec![None; 700];
        let mut rng = crate::rng::SeededRng::new(5);
        for step in 0..3000 {
            let id = rng.below(700) as u32;
            let l = lm(step as f64);
            assert_eq!(map.insert(id, l), model[id as usize].replace(l));
            let probe = rng.below(800) as u32;
            assert_eq!(
                map.get(probe),
                model.get(probe as usize).and_then(Option::as_ref)
            );
        }
        assert_eq!(map.len(), model.iter().flatten().count());
        let listed: alloc::vec::Vec<(u32, Landmark)> = map.iter().map(|(i, l)| (i, *l)).collect();
        let want: alloc::vec::Vec<(u32, Landmark)> = model
            .iter()
            .enumerate()
            .filter_map(|(i, l)| l.map(|l| (i as u32, l)))
            .collect();
        assert_eq!(listed, want);
        assert!(map.get(u32::MAX).is_none());
        map.insert(u32::MAX, lm(1.0));
        assert_eq!(map.get(u32::MAX), Some(&lm(1.0)));
    }

    #[test]
    fn clones_share_storage_and_updates_copy_only_one_path() {
        let mut a = LandmarkMap::new();
        for id in 0..60 {
            a.insert(id, lm(id as f64));
        }
        let nodes = a.node_count();
        assert_eq!(nodes, 1 + 8, "60 landmarks: one root over 8 leaves");
        let mut b = a.clone();
        assert_eq!(a.shared_nodes_with(&b), nodes);
        b.get_mut(17).unwrap().mean[0] = 1e3;
        assert_eq!(a.get(17), Some(&lm(17.0)), "the original is untouched");
        assert_eq!(b.get(17).unwrap().mean[0], 1e3);
        // Root and one leaf were copied; the other seven leaves are still shared.
        assert_eq!(a.shared_nodes_with(&b), nodes - 2);
        // A second update on the same path mutates in place.
        b.get_mut(16).unwrap().mean[0] = 2e3;
        assert_eq!(a.shared_nodes_with(&b), nodes - 2);
        assert_eq!(a.get(16), Some(&lm(16.0)));
        assert!(b.get_mut(99).is_none());
        assert_eq!(a.shared_nodes_with(&b), nodes - 2, "a miss copies nothing");
        assert!(b.leaf_mut(99).is_none());
        assert_eq!(a.shared_nodes_with(&b), nodes - 2, "a miss copies nothing");
        // One leaf for ids 40–47: one more node copied, the others' landmarks untouched.
        let leaf = b.leaf_mut(42).unwrap();
        assert_eq!(LandmarkMap::leaf_key(42), LandmarkMap::leaf_key(47));
        leaf[LandmarkMap::leaf_slot(42)].as_mut().unwrap().mean[1] = 5.0;
        leaf[LandmarkMap::leaf_slot(47)].as_mut().unwrap().mean[1] = 6.0;
        assert_eq!(a.shared_nodes_with(&b), nodes - 3);
        assert_eq!(
            (b.get(42).unwrap().mean[1], b.get(47).unwrap().mean[1]),
            (5.0, 6.0)
        );
        assert_eq!((a.get(42), a.get(47)), (Some(&lm(42.0)), Some(&lm(47.0))));
        assert_eq!(b.len(), 60);
    }
}
