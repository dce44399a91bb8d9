//! Time per measurement update of the particle filter (N = 16, 32, 64, 128 particles, 50
//! matched features — the issue's target is ≤ 100 µs at N = 64), against the EKF baseline on
//! the same observations in the same run, and the whole stage on a simulated flight.
//!
//! ```text
//! cargo bench --bench pf
//! ```

#[path = "../examples/common/vio_frame.rs"]
mod vio_frame;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use nalgebra::Vector3;

use evstream::estimate::camera::PinholeCamera;
use evstream::estimate::ekf::{EkfParams, Eskf};
use evstream::estimate::imu::{NavState, gravity_world};
use evstream::estimate::pf::{ParticleFilter, PfParams, pf_stage};
use evstream::estimate::track::merge_inputs;
use evstream::estimate::vio::{VioFilter, VioParams};
use evstream::event::TimeDelta;
use evstream::sim::flight::{Flight, FlightConfig};
use evstream::stage::Stage;

fn updates(c: &mut Criterion) {
    // Hovering: zero velocity and the specific force of gravity, so that however many
    // iterations criterion runs, the filter stays where the observations were taken (a
    // filter that drifted off them would time a degenerate update).
    let state = NavState {
        p: Vector3::new(5.0, 5.0, 1.5),
        v: Vector3::zeros(),
        q: nalgebra::UnitQuaternion::from_euler_angles(-1.5, 0.1, 0.3),
        ..NavState::default()
    };
    let hover = -(state.q.inverse() * gravity_world());
    let obs = vio_frame::observations(&state, 50, 7);
    let mut g = c.benchmark_group("vio_update_50_features");
    g.throughput(Throughput::Elements(1));
    for n in [16usize, 32, 64, 128] {
        let mut pf = ParticleFilter::new(
            PfParams {
                particles: n,
                ..PfParams::default()
            },
            PinholeCamera::DVS240,
        )
        .unwrap();
        pf.reset(&state);
        g.bench_with_input(BenchmarkId::new("pf", n), &n, |b, _| {
            b.iter(|| {
                // One frame: the IMU steps since the last update, then the update.
                pf.propagate(&hover, &Vector3::zeros(), 0.005);
                pf.propagate(&hover, &Vector3::zeros(), 0.005);
                pf.update(&obs, 0.01);
            })
        });
        let (est, _) = pf.estimate();
        let off = (est.p - state.p).norm();
        assert!(
            off < 0.05,
            "PF{n} drifted {off} m off the observed pose: not a real update"
        );
        assert!(
            pf.stats().feature_poses > 0,
            "the feature pose was never computed"
        );
    }
    let mut ekf = Eskf::new(EkfParams::default(), PinholeCamera::DVS240).unwrap();
    ekf.reset(&state);
    g.bench_function("ekf", |b| {
        b.iter(|| {
            ekf.propagate(&hover, &Vector3::zeros(), 0.005);
            ekf.propagate(&hover, &Vector3::zeros(), 0.005);
            ekf.update(&obs, 0.01);
        })
    });
    let (est, _) = ekf.estimate();
    assert!(
        (est.p - state.p).norm() < 0.05,
        "EKF drifted off the observed pose"
    );
    g.finish();
}

fn stage(c: &mut Criterion) {
    let flight = Flight::generate(&FlightConfig {
        duration: TimeDelta::from_secs(5),
        ..FlightConfig::new(77)
    });
    let inputs = merge_inputs(&flight.imu, &flight.tracks);
    let mut g = c.benchmark_group("pf_stage_flight_5s");
    g.sample_size(10);
    g.throughput(Throughput::Elements(inputs.len() as u64));
    g.bench_function("pf64", |b| {
        b.iter(|| {
            let mut s = pf_stage(
                PfParams::default(),
                VioParams::default(),
                flight.config.camera,
                flight.initial_state(),
                flight.imu[0].t,
            )
            .unwrap();
            let mut out = Vec::with_capacity(1024);
            s.process(&inputs, &mut out);
            s.flush(&mut out);
            out.len()
        })
    });
    g.finish();
}

criterion_group!(benches, updates, stage);
criterion_main!(benches);
