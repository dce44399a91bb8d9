//! "No allocation per event": a counting global allocator proves that stages, once warmed up on
//! their largest packet, allocate nothing while processing.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use evstream::event::TimeDelta;
use evstream::event::{Event, SensorSize};
use evstream::filter::baf::{BackgroundActivity, BafParams};
use evstream::filter::femf8n::{Femf8n, Femf8nParams};
use evstream::filter::hot_pixel::{HotPixel, HotPixelParams};
use evstream::filter::knoise::{KNoise, KNoiseParams};
use evstream::filter::refractory::{Refractory, RefractoryParams};
use evstream::filter::stcf::{Stcf, StcfParams};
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

/// Processes every packet once to warm up (and flushes), then again, shifted in time by a whole
/// number of seconds so that windowed stages see the same windows, counting allocations.
fn steady_state_allocations<S: Stage<In = Event, Out = Event>>(
    stage: &mut S,
    events: &[Event],
) -> u64 {
    let mut out = Vec::with_capacity(4096);
    for packet in events.chunks(4096) {
        out.clear();
        stage.process(packet, &mut out);
    }
    // Release what a windowed stage still holds, so that the second pass starts like the first.
    out.clear();
    stage.flush(&mut out);
    let span = (events.last().unwrap().t - events[0].t).as_micros() + 1_000;
    let shift = evstream::event::TimeDelta((span / 1_000_000 + 1) * 1_000_000);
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
fn every_denoiser_allocates_nothing_per_event() {
    let s = SensorSize::DAVIS240;
    for name in common::SLICES {
        let events = common::slice(name);
        let mut stcf = Stcf::new(s, StcfParams::default()).unwrap();
        assert_eq!(
            steady_state_allocations(&mut stcf, &events),
            0,
            "stcf {name}"
        );
        let mut knoise = KNoise::new(s, KNoiseParams::default()).unwrap();
        assert_eq!(
            steady_state_allocations(&mut knoise, &events),
            0,
            "knoise {name}"
        );
        let mut refractory = Refractory::new(s, RefractoryParams::default()).unwrap();
        assert_eq!(
            steady_state_allocations(&mut refractory, &events),
            0,
            "refractory {name}"
        );
        // Calibrating throughout (the default 1 s), and calibrated after 2 ms.
        for calibration in [TimeDelta::from_secs(1), TimeDelta::from_millis(2)] {
            let p = HotPixelParams {
                calibration,
                min_count: 3,
                ..HotPixelParams::default()
            };
            let mut hot = HotPixel::new(s, p).unwrap();
            assert_eq!(
                steady_state_allocations(&mut hot, &events),
                0,
                "hot_pixel {name}"
            );
        }
        for k in [1, 5, 10] {
            for window in [TimeDelta::from_millis(10), TimeDelta::from_micros(300)] {
                let p = Femf8nParams {
                    window,
                    ..Femf8nParams::with_k(k)
                };
                let mut femf = Femf8n::new(s, p).unwrap();
                assert_eq!(
                    steady_state_allocations(&mut femf, &events),
                    0,
                    "femf8n {name} {p:?}"
                );
            }
        }
    }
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
    let mut denoisers = Registry::standard()
        .build_text(
            "hot_pixel(calibration_us=3000, min_count=4) -> refractory -> femf8n(window_us=2000) \
             -> stcf(k=1) -> knoise",
            &ctx,
        )
        .unwrap();
    assert_eq!(steady_state_allocations(&mut denoisers, &events), 0);
}

#[test]
fn the_counter_sees_allocations() {
    let before = allocations();
    let v: Vec<u64> = Vec::with_capacity(100);
    assert!(allocations() > before);
    drop(v);
}

/// The particle filter's SLAM update allocates nothing after warm-up, on its default pose
/// step (the shared MSCKF part: feature lists from a preallocated pool, the batched update in
/// a workspace sized at construction) and on the FastSLAM 2.0 pose step
/// (`SlamParams::msckf = false`); and the MSCKF-EKF baseline (the same implementation) alike,
/// with SLAM features in the state (the default) initialised, updated and marginalised.
#[test]
fn a_particle_filter_update_allocates_nothing() {
    use evstream::estimate::ekf::msckf::{MsckfParams, msckf_stage};
    use evstream::estimate::pf::slam::SlamParams;
    use evstream::estimate::pf::{PfParams, PfStage, pf_stage};
    use evstream::estimate::track::{VioInput, merge_inputs};
    use evstream::estimate::vio::VioParams;
    use evstream::sim::flight::{Flight, FlightConfig};
    let flight = Flight::generate(&FlightConfig {
        duration: evstream::event::TimeDelta::from_secs(3),
        ..FlightConfig::new(31)
    });
    let inputs: Vec<VioInput> = merge_inputs(&flight.imu, &flight.tracks);
    // Warm up on the first second (buffers grow to their bounds), then count.
    let split = inputs.partition_point(|i| evstream::event::Timed::time(i).0 < 1_000_000);
    for msckf in [true, false] {
        let mut stage = pf_stage(
            PfParams {
                slam: SlamParams {
                    msckf,
                    ..SlamParams::default()
                },
                ..PfParams::default()
            },
            VioParams::default(),
            flight.config.camera,
            flight.initial_state(),
            flight.imu[0].t,
        )
        .unwrap();
        let mut out = Vec::with_capacity(inputs.len());
        stage.process(&inputs[..split], &mut out);
        let msckf_stats = |stage: &PfStage| {
            stage
                .filter()
                .particle_maps()
                .and_then(|m| m.msckf())
                .map(|m| m.stats())
        };
        let warm = msckf_stats(&stage);
        let (updates_warm, before) = (stage.vio_stats().updates, allocations());
        for packet in inputs[split..].chunks(256) {
            stage.process(packet, &mut out);
        }
        let allocated = allocations() - before;
        let updates = stage.vio_stats().updates - updates_warm;
        assert!(updates > 100, "{updates}");
        if msckf {
            // The default path did use features (multi-state constraints) while counted.
            let (warm, end) = (warm.unwrap(), msckf_stats(&stage).unwrap());
            assert!(
                end.features - warm.features > 50 && end.batches - warm.batches > 20,
                "{warm:?} -> {end:?}"
            );
            // ... and SLAM features in its state (initialised and updated while counted).
            assert!(
                end.slam_initialised > warm.slam_initialised
                    && end.slam_updates - warm.slam_updates > 50,
                "{warm:?} -> {end:?}"
            );
        }
        assert_eq!(allocated, 0, "msckf: {msckf}");
    }
    let mut stage = msckf_stage(
        MsckfParams::default(),
        VioParams::default(),
        flight.config.camera,
        flight.initial_state(),
        flight.imu[0].t,
    )
    .unwrap();
    let mut out = Vec::with_capacity(inputs.len());
    stage.process(&inputs[..split], &mut out);
    let (warm, before) = (stage.filter().stats(), allocations());
    for packet in inputs[split..].chunks(256) {
        stage.process(packet, &mut out);
    }
    let end = stage.filter().stats();
    assert!(end.features - warm.features > 50, "{warm:?} -> {end:?}");
    assert!(
        end.slam_initialised > warm.slam_initialised && end.slam_updates - warm.slam_updates > 50,
        "{warm:?} -> {end:?}"
    );
    assert_eq!(allocations() - before, 0, "msckf-ekf");
}
