//! Stages from closures: [`filter_fn`] keeps the items a predicate accepts, [`map_fn`] turns
//! each item into another. For a quick custom step in a pipeline without writing a type.

use alloc::vec::Vec;
use core::fmt;
use core::marker::PhantomData;

use super::{Stage, StageStats};

/// A filter stage from a predicate: see [`filter_fn`].
pub struct FilterFn<T, F> {
    name: &'static str,
    keep: F,
    stats: StageStats,
    _items: PhantomData<fn(&T)>,
}

/// A stage that passes on the items for which `keep` returns `true`, in order, and counts the
/// others as filtered. `name` is its name in stats.
///
/// ```
/// use evstream::event::{Event, Timestamp};
/// use evstream::stage::{filter_fn, Stage};
/// let mut on_only = filter_fn("on_only", |e: &Event| e.polarity);
/// let mut out = Vec::new();
/// on_only.process(&[Event::new(Timestamp(1), 0, 0, true), Event::new(Timestamp(2), 0, 0, false)], &mut out);
/// assert_eq!(out.len(), 1);
/// assert_eq!(on_only.stats().filtered, 1);
/// ```
pub fn filter_fn<T, F>(name: &'static str, keep: F) -> FilterFn<T, F>
where
    T: Clone,
    F: FnMut(&T) -> bool,
{
    FilterFn {
        name,
        keep,
        stats: StageStats::default(),
        _items: PhantomData,
    }
}

impl<T, F> fmt::Debug for FilterFn<T, F> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("FilterFn")
            .field("name", &self.name)
            .field("stats", &self.stats)
            .finish()
    }
}

impl<T: Clone, F: FnMut(&T) -> bool> Stage for FilterFn<T, F> {
    type In = T;
    type Out = T;

    fn process(&mut self, input: &[T], out: &mut Vec<T>) {
        let before = out.len();
        out.extend(input.iter().filter(|item| (self.keep)(item)).cloned());
        self.stats.count_filter(input.len(), out.len() - before);
    }

    fn stats(&self) -> StageStats {
        self.stats
    }

    fn name(&self) -> &str {
        self.name
    }
}

/// A one-to-one transforming stage from a function: see [`map_fn`].
pub struct MapFn<I, O, F> {
    name: &'static str,
    map: F,
    stats: StageStats,
    _items: PhantomData<fn(&I) -> O>,
}

/// A stage that emits `map(item)` for every item, in order. The output must carry a time no
/// earlier than the input's for the chain to stay ordered.
pub fn map_fn<I, O, F>(name: &'static str, map: F) -> MapFn<I, O, F>
where
    F: FnMut(&I) -> O,
{
    MapFn {
        name,
        map,
        stats: StageStats::default(),
        _items: PhantomData,
    }
}

impl<I, O, F> fmt::Debug for MapFn<I, O, F> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("MapFn")
            .field("name", &self.name)
            .field("stats", &self.stats)
            .finish()
    }
}

impl<I, O, F: FnMut(&I) -> O> Stage for MapFn<I, O, F> {
    type In = I;
    type Out = O;

    fn process(&mut self, input: &[I], out: &mut Vec<O>) {
        out.extend(input.iter().map(&mut self.map));
        self.stats.items_in += input.len() as u64;
        self.stats.items_out += input.len() as u64;
    }

    fn stats(&self) -> StageStats {
        self.stats
    }

    fn name(&self) -> &str {
        self.name
    }
}
