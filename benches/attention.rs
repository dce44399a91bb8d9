//! Throughput of the attention stages (`Throughput::Elements` = events), on real data.
//!
//! - `apm/real_shapes_5m/l=L`: the Attention Priority Map (`n_a = 250`, `ω = 0.5`) at the window
//!   sizes `l = 5, 7, 15, 40` over the bundled ECD shapes_rotation slice (DAVIS240C) repeated
//!   with shifted timestamps to 5 M events. Target: ≥ 20 M ev/s at `l = 7`.
//! - `apm/real_boxes_5m/l=7`: the same on the textured boxes_rotation slice.
//! - `saliency/real_shapes_5m/...`: saliency sampling, adaptive (keep 0.3, the default) and
//!   fixed `τ`.
//! - `baf/real_shapes_5m`: the background-activity filter on the same stream, measured in the
//!   same run as a reference point (see `benches/baf.rs`).
//!
//! - `apm_cpu/...`, `baf_cpu/real_shapes_5m`: APM at `l = 5, 7, 15, 40` and BAF on the same
//!   stream, timed in **thread CPU time** (`common::ThreadCpu`) instead of wall time: on the
//!   shared 2-core machine wall time mostly measures how often the thread was descheduled.
//!
//! Events go through in packets of 4096, as a reader delivers them; a fresh stage per iteration.

mod common;

use criterion::measurement::Measurement;
use criterion::{BatchSize, Criterion, Throughput, criterion_group, criterion_main};
use evstream::event::{Event, SensorSize};
use evstream::filter::apm::{Apm, ApmParams};
use evstream::filter::baf::{BackgroundActivity, BafParams};
use evstream::filter::saliency::{Saliency, SaliencyParams};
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
    out.len()
}

/// APM at the window sizes given per stream (group `apm_group`) and BAF on the first stream
/// (group `baf_group`), in whatever measurement `c` uses.
fn apm_and_baf<M: Measurement>(
    c: &mut Criterion<M>,
    (apm_group, baf_group): (&str, &str),
    streams: &[(&str, &[Event], &[u16])],
) {
    let sensor = SensorSize::DAVIS240;
    let mut out = Vec::with_capacity(streams.iter().map(|s| s.1.len()).max().unwrap_or(0));
    let mut group = c.benchmark_group(apm_group);
    group.sample_size(10);
    for &(name, events, ls) in streams {
        group.throughput(Throughput::Elements(events.len() as u64));
        for &l in ls {
            let params = ApmParams {
                l,
                ..ApmParams::default()
            };
            group.bench_function(format!("{name}/l={l}"), |b| {
                b.iter_batched_ref(
                    || Apm::new(sensor, params).unwrap(),
                    |apm| run(apm, events, &mut out),
                    BatchSize::PerIteration,
                )
            });
        }
    }
    group.finish();
    let (name, events, _) = streams[0];
    let mut group = c.benchmark_group(baf_group);
    group.sample_size(10);
    group.throughput(Throughput::Elements(events.len() as u64));
    group.bench_function(name, |b| {
        b.iter_batched_ref(
            || BackgroundActivity::new(sensor, BafParams::default()).unwrap(),
            |f| run(f, events, &mut out),
            BatchSize::PerIteration,
        )
    });
    group.finish();
}

fn bench(c: &mut Criterion) {
    let sensor = SensorSize::DAVIS240;
    let shapes = common::real_5m().1;
    let boxes = common::repeated(&common::bundled("boxes_rotation"), 5_000_000);
    apm_and_baf(
        c,
        ("apm", "baf"),
        &[
            ("real_shapes_5m", &shapes, &[5, 7, 15, 40]),
            ("real_boxes_5m", &boxes, &[7]),
        ],
    );

    let mut out = Vec::with_capacity(shapes.len());
    let mut group = c.benchmark_group("saliency");
    group.sample_size(10);
    group.throughput(Throughput::Elements(shapes.len() as u64));
    for (name, params) in [
        ("real_shapes_5m/keep=0.3", SaliencyParams::default()),
        ("real_shapes_5m/tau=1", SaliencyParams::fixed(1.0)),
        (
            "real_shapes_5m/radius=3",
            SaliencyParams {
                radius: 3,
                ..SaliencyParams::default()
            },
        ),
    ] {
        group.bench_function(name, |b| {
            b.iter_batched_ref(
                || Saliency::new(sensor, params).unwrap(),
                |s| run(s, &shapes, &mut out),
                BatchSize::PerIteration,
            )
        });
    }
    group.finish();
}

/// APM and BAF side by side in thread CPU time.
fn bench_cpu<M: Measurement>(c: &mut Criterion<M>) {
    let shapes = common::real_5m().1;
    apm_and_baf(
        c,
        ("apm_cpu", "baf_cpu"),
        &[("real_shapes_5m", &shapes, &[5, 7, 15, 40])],
    );
}

criterion_group!(benches, bench);
criterion_group! {
    name = cpu;
    config = Criterion::default().with_measurement(common::ThreadCpu);
    targets = bench_cpu
}
criterion_main!(benches, cpu);
