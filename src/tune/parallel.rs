//! Parallel evaluation with results in a fixed order (`std`): the work is items `0..n`, taken
//! by `threads` scoped threads from a shared counter, each result stored at its item's index —
//! so the output is the same `Vec` whatever the thread count or scheduling.

use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use super::anneal::BatchCost;

/// `f(0), …, f(n − 1)` computed on up to `threads` threads (0 = the machine's available
/// parallelism), in index order. Panics in `f` propagate.
pub fn par_map<T: Send>(threads: usize, n: usize, f: impl Fn(usize) -> T + Sync) -> Vec<T> {
    let threads = effective_threads(threads).min(n.max(1));
    if threads <= 1 {
        return (0..n).map(f).collect();
    }
    let next = AtomicUsize::new(0);
    let slots: Vec<Mutex<Option<T>>> = (0..n).map(|_| Mutex::new(None)).collect();
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= n {
                        break;
                    }
                    let v = f(i);
                    *slots[i].lock().unwrap_or_else(|e| e.into_inner()) = Some(v);
                }
            });
        }
    });
    slots
        .into_iter()
        .map(|m| {
            m.into_inner()
                .unwrap_or_else(|e| e.into_inner())
                .expect("every item was computed")
        })
        .collect()
}

/// The thread count `par_map` uses for a request (0 = available parallelism).
pub fn effective_threads(threads: usize) -> usize {
    if threads == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        threads
    }
}

/// A [`BatchCost`] evaluating a pure cost function of one candidate on `threads` threads.
#[derive(Clone, Copy, Debug)]
pub struct Parallel<F> {
    /// The cost of one candidate.
    pub cost: F,
    /// Threads (0 = available parallelism).
    pub threads: usize,
}

impl<F: Fn(&[f64]) -> f64 + Sync> BatchCost for Parallel<F> {
    fn costs(&mut self, candidates: &[Vec<f64>], out: &mut [f64]) {
        let f = &self.cost;
        let v = par_map(self.threads, candidates.len(), |i| f(&candidates[i]));
        out.copy_from_slice(&v);
    }
}
