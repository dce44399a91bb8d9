//! Time per FastSLAM step (`Throughput::Elements` = steps): one control prediction, one update
//! with that step's observations, the pose estimate, resampling when degenerate.
//!
//! - `fastslam_step/<algo>/100p_60lm`: paper 003's 50 × 50 m world with 60 landmarks, all
//!   already in every particle's map, 100 particles, control and observations at 10 Hz (about
//!   30 observations per step: 30 m range, 180° field of view). The filter is first run over
//!   the scenario until every landmark is mapped; each iteration then runs the next 50 steps
//!   from a clone of that state (a clone shares all maps, as after a resampling).
//! - `fastslam_step/fs1/100p_8lm_shared`: the shared PythonRobotics log seed0 (8 landmarks,
//!   100 particles, FastSLAM 1.0 — the setting of the Python reference's ~42 ms per step),
//!   read from `../shared/data/planar_slam/` (or `$EVSTREAM_SHARED_DATA/planar_slam/`);
//!   skipped with a message when absent.
//!
//! On a loaded machine wall time measures the scheduler too; `examples/fastslam_cpu_time.rs`
//! times the same set-up by the thread's CPU time.

use std::path::{Path, PathBuf};

use criterion::{BatchSize, Criterion, Throughput, criterion_group, criterion_main};
use evstream::estimate::fastslam::{Algorithm, FastSlam};
use evstream::sim::planar::{LogStep, PlanarLog, Scenario};

#[path = "../examples/common/fastslam_warm.rs"]
mod fastslam_warm;
use fastslam_warm::warm;

const STEPS: usize = 50;

fn run(f: &mut FastSlam, steps: &[LogStep], dt: f64) -> f64 {
    let mut acc = 0.0;
    for s in steps {
        f.step(&s.ud, dt, &s.z);
        acc += f.estimate().mean[0];
    }
    acc
}

fn shared_log() -> Option<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let candidates = [
        std::env::var_os("EVSTREAM_SHARED_DATA").map(|d| PathBuf::from(d).join("planar_slam")),
        Some(root.join("../shared/data/planar_slam")),
        Some(root.join("../../shared/data/planar_slam")),
    ];
    candidates
        .into_iter()
        .flatten()
        .map(|d| d.join("fastslam_scenario_seed0.json"))
        .find(|f| f.exists())
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("fastslam_step");
    group.sample_size(30);
    let scenario = Scenario {
        dt: 0.1,
        observe_every: 1,
        ..Scenario::paper_50x50()
    };
    let log = scenario.generate(1).unwrap();
    for algo in Algorithm::ALL {
        let (filter, start) = warm(&log, algo, 100);
        let steps = &log.steps[start..start + STEPS];
        let seen: usize = steps.iter().map(|s| s.z.len()).sum();
        eprintln!(
            "fastslam_step/{}: from step {start}, {:.1} observations per step",
            algo.name(),
            seen as f64 / STEPS as f64
        );
        group.throughput(Throughput::Elements(STEPS as u64));
        group.bench_function(format!("{}/100p_60lm", algo.name()), |b| {
            b.iter_batched(
                || filter.clone(),
                |mut f| run(&mut f, steps, log.dt),
                BatchSize::SmallInput,
            )
        });
    }
    match shared_log() {
        Some(path) => {
            let log = PlanarLog::from_json(&std::fs::read(&path).unwrap()).unwrap();
            let f = FastSlam::new(
                log.filter_params(Algorithm::FastSlam1, 100),
                log.initial_pose,
                1,
            )
            .unwrap();
            group.throughput(Throughput::Elements(log.steps.len() as u64));
            group.bench_function("fs1/100p_8lm_shared", |b| {
                b.iter_batched(
                    || f.clone(),
                    |mut f| run(&mut f, &log.steps, log.dt),
                    BatchSize::SmallInput,
                )
            });
        }
        None => eprintln!(
            "fastslam_step/fs1/100p_8lm_shared: skipped, ../shared/data/planar_slam not found"
        ),
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
