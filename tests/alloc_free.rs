//! "No allocation per event": a counting global allocator proves that stages, once warmed up on
//! their largest packet, allocate nothing while processing.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use evstream::event::{Event, SensorSize};
use evstream::filter::baf::{BackgroundActivity, BafParams};
use evstream::spec::{BuildContext, Registry};
use evstream::stage::Stage;

mod common;

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

// SAFETY: every call is forwarded unchanged to the system allocator; the only addition is a
// thread-local counter update, which itself never allocates (const-initialised `Cell`).
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.with(|a| a.set(a.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `alloc`/`realloc` above, i.e. from `System`.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.with(|a| a.set(a.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations() -> u64 {
    ALLOCATIONS.with(Cell::get)
}

/// Processes every packet once to warm up, then again (shifted in time) counting allocations.
fn steady_state_allocations<S: Stage<In = Event, Out = Event>>(
    stage: &mut S,
    events: &[Event],
) -> u64 {
    let mut out = Vec::with_capacity(4096);
    for packet in events.chunks(4096) {
        out.clear();
        stage.process(packet, &mut out);
    }
    let shift = events.last().unwrap().t - events[0].t + evstream::event::TimeDelta(1_000);
    let later: Vec<Event> = events
        .iter()
        .map(|e| Event {
            t: e.t + shift,
            ..*e
        })
        .collect();
    let before = allocations();
    for packet in later.chunks(4096) {
        out.clear();
        stage.process(packet, &mut out);
    }
    allocations() - before
}

#[test]
fn the_background_activity_filter_allocates_nothing_per_event() {
    let events = common::slice("boxes_rotation");
    let mut baf = BackgroundActivity::new(SensorSize::DAVIS240, BafParams::default()).unwrap();
    assert_eq!(steady_state_allocations(&mut baf, &events), 0);
}

#[test]
fn a_spec_built_chain_allocates_nothing_per_packet() {
    let events = common::slice("poster_rotation");
    let ctx = BuildContext {
        sensor: SensorSize::DAVIS240,
    };
    let mut chain = Registry::standard()
        .build_text("baf -> baf(window_us=500) -> baf", &ctx)
        .unwrap();
    assert_eq!(steady_state_allocations(&mut chain, &events), 0);
}

#[test]
fn the_counter_sees_allocations() {
    let before = allocations();
    let v: Vec<u64> = Vec::with_capacity(100);
    assert!(allocations() > before);
    drop(v);
}

#[test]
fn a_particle_filter_update_allocates_nothing() {
    use evstream::estimate::pf::{PfParams, pf_stage};
    use evstream::estimate::track::{VioInput, merge_inputs};
    use evstream::estimate::vio::VioParams;
    use evstream::sim::flight::{Flight, FlightConfig};
    let flight = Flight::generate(&FlightConfig {
        duration: evstream::event::TimeDelta::from_secs(3),
        ..FlightConfig::new(31)
    });
    let inputs: Vec<VioInput> = merge_inputs(&flight.imu, &flight.tracks);
    let mut stage = pf_stage(
        PfParams::default(),
        VioParams::default(),
        flight.config.camera,
        flight.initial_state(),
        flight.imu[0].t,
    )
    .unwrap();
    let mut out = Vec::with_capacity(inputs.len());
    // Warm up on the first second (buffers grow to their bounds), then count.
    let split = inputs.partition_point(|i| evstream::event::Timed::time(i).0 < 1_000_000);
    stage.process(&inputs[..split], &mut out);
    let before = allocations();
    for packet in inputs[split..].chunks(256) {
        stage.process(packet, &mut out);
    }
    let updates = stage.vio_stats().updates;
    assert!(updates > 100, "{updates}");
    assert_eq!(allocations() - before, 0);
}
