//! Throughput of the denoisers (`Throughput::Elements` = events), side by side in one run.
//!
//! - `denoise/<filter>/real_shapes_5m`: the bundled ECD shapes_rotation slice (DAVIS240C)
//!   repeated with shifted timestamps to 5 M events — the stream `scripts/bench_denoise_vs_dv.py`
//!   also times dv-processing's `BackgroundActivityNoiseFilter` and `KNoiseFilter` on;
//! - `denoise/<filter>/synthetic_346x260`: moving edges plus 1 Hz/pixel noise on a DAVIS346,
//!   about 4 M events.
//!
//! Every filter at its defaults (`femf8n`: k = 5, Δt = 10 ms, the paper's timed setting, and
//! `femf8n_t37` the same with T_dist = 37, which needs 3 matching slots), in packets of 4096 as a
//! reader delivers them, a fresh filter per iteration (its construction is timed too), flushed at
//! the end.
//!
//! **Measured in thread CPU time** (`clock_gettime(CLOCK_THREAD_CPUTIME_ID)`), not wall time: the
//! benches run on a 2-core machine shared with other work, where wall time mostly measures how
//! often the thread was descheduled. `scripts/bench_denoise_vs_dv.py` times dv-processing the same
//! way (`time.thread_time()`). `EVSTREAM_BENCH_WALL=1` measures wall time instead.
//!
//!     cargo bench --bench denoise

mod common;

use common::ThreadCpu;
use criterion::measurement::Measurement;
use criterion::{BatchSize, BenchmarkId, Criterion, Throughput};
use evstream::event::{Event, SensorSize};
use evstream::filter::baf::{BackgroundActivity, BafParams};
use evstream::filter::femf8n::{Femf8n, Femf8nParams};
use evstream::filter::hot_pixel::{HotPixel, HotPixelParams};
use evstream::filter::knoise::{KNoise, KNoiseParams};
use evstream::filter::refractory::{Refractory, RefractoryParams};
use evstream::filter::stcf::{Stcf, StcfParams};
use evstream::stage::Stage;

const PACKET: usize = 4096;

fn run<S: Stage<In = Event, Out = Event>>(
    mut stage: S,
    events: &[Event],
    out: &mut Vec<Event>,
) -> usize {
    out.clear();
    for packet in events.chunks(PACKET) {
        stage.process(packet, out);
    }
    stage.flush(out);
    out.len()
}

fn bench<M: Measurement>(c: &mut Criterion<M>) {
    let mut group = c.benchmark_group("denoise");
    group.sample_size(20);
    for (stream, (sensor, events)) in [
        ("real_shapes_5m", common::real_5m()),
        ("synthetic_346x260", common::synthetic_346()),
    ] {
        let sensor: SensorSize = sensor;
        group.throughput(Throughput::Elements(events.len() as u64));
        let mut out = Vec::with_capacity(events.len());
        let mut bench = |name: &str, f: &mut dyn FnMut(&[Event], &mut Vec<Event>) -> usize| {
            group.bench_function(BenchmarkId::new(name, stream), |b| {
                b.iter_batched_ref(|| (), |_| f(&events, &mut out), BatchSize::PerIteration)
            });
        };
        bench("baf", &mut |e, o| {
            run(
                BackgroundActivity::new(sensor, BafParams::default()).unwrap(),
                e,
                o,
            )
        });
        bench("stcf", &mut |e, o| {
            run(Stcf::new(sensor, StcfParams::default()).unwrap(), e, o)
        });
        bench("knoise", &mut |e, o| {
            run(KNoise::new(sensor, KNoiseParams::default()).unwrap(), e, o)
        });
        bench("refractory", &mut |e, o| {
            run(
                Refractory::new(sensor, RefractoryParams::default()).unwrap(),
                e,
                o,
            )
        });
        bench("hot_pixel", &mut |e, o| {
            run(
                HotPixel::new(sensor, HotPixelParams::default()).unwrap(),
                e,
                o,
            )
        });
        bench("femf8n", &mut |e, o| {
            run(Femf8n::new(sensor, Femf8nParams::default()).unwrap(), e, o)
        });
        // A threshold needing 3 matching slots: the bit count runs 3 rounds instead of 1.
        bench("femf8n_t37", &mut |e, o| {
            let p = Femf8nParams {
                t_dist: 37,
                ..Femf8nParams::default()
            };
            run(Femf8n::new(sensor, p).unwrap(), e, o)
        });
    }
    group.finish();
}

fn main() {
    if std::env::var_os("EVSTREAM_BENCH_WALL").is_some() {
        let mut c = Criterion::default().configure_from_args();
        bench(&mut c);
        c.final_summary();
    } else {
        let mut c = Criterion::default()
            .with_measurement(ThreadCpu)
            .configure_from_args();
        bench(&mut c);
        c.final_summary();
    }
}
