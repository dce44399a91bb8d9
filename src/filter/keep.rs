//! [`keep_where`]: appending the events a test keeps, without a branch per event.

use alloc::vec::Vec;

use crate::event::Event;

/// Appends to `out`, in order, the events of `input` for which `keep` (called once per event,
/// in order) returns `true`; returns how many were kept.
///
/// Whether a noisy event is kept is close to a coin flip, so `if keep { out.push(e) }`
/// mispredicts often. Instead every event is written to the next free slot of `out`'s spare
/// capacity and the slot index advances by the test's result: the loop has no data-dependent
/// branch (the same scheme as [`baf`](super::baf)).
#[inline(always)]
pub(crate) fn keep_where(
    input: &[Event],
    out: &mut Vec<Event>,
    mut keep: impl FnMut(&Event) -> bool,
) -> usize {
    out.reserve(input.len());
    let start = out.len();
    let slots = &mut out.spare_capacity_mut()[..input.len()];
    let mut kept = 0usize;
    for e in input {
        let k = keep(e);
        // kept ≤ the index of `e` < slots.len(): the bounds check never fails.
        slots[kept].write(*e);
        kept += usize::from(k);
    }
    // SAFETY: `kept ≤ input.len() ≤` the spare capacity reserved above, and slots `0..kept`
    // are initialised: slot j was written when the j-th kept event was processed, and every
    // later write went to a slot ≥ j + 1 (a write to slot `kept` of a rejected event is
    // overwritten by the next write or left beyond the new length). `Event` is `Copy`, so no
    // destructor is skipped. Tested by `keeps_in_order_and_appends` and by every filter's
    // tests against its reference.
    unsafe { out.set_len(start + kept) };
    kept
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::event::Timestamp;

    #[test]
    fn keeps_in_order_and_appends() {
        let input: Vec<Event> = (0..10)
            .map(|t| Event::new(Timestamp(t), 0, 0, true))
            .collect();
        let mut out = vec![Event::new(Timestamp(-1), 1, 1, false)];
        let mut calls = Vec::new();
        let n = keep_where(&input, &mut out, |e| {
            calls.push(e.t.0);
            e.t.0 % 3 == 0
        });
        assert_eq!(n, 4);
        assert_eq!(calls, (0..10).collect::<Vec<_>>());
        let times: Vec<i64> = out.iter().map(|e| e.t.0).collect();
        assert_eq!(times, [-1, 0, 3, 6, 9]);
        assert_eq!(keep_where(&[], &mut out, |_| true), 0);
        assert_eq!(out.len(), 5);
    }
}
