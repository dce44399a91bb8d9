//! Thread CPU time per measurement update of the default SLAM particle filter (N particles,
//! the shared MSCKF part, `pf::slam`) and of the MSCKF-EKF baseline on simulated warehouse
//! flights — the workload `vio_eval` reports, without the simulation: the flight and its
//! tracks are generated first, then only the stage's `process` is timed. Unlike the hovering
//! frame of `pf_cpu_time`, whose tracks never gain parallax (no feature is ever triangulated,
//! so no multi-state constraint is ever applied), these flights use hundreds of features a
//! second. Also prints the MSCKF's batched-update counts (batches, projected rows, clone
//! columns) — what the update's cost scales with.
//!
//! ```text
//! cargo run --release --example vio_cpu_time [-- --seeds 1001-1003 --duration 10 --particles 64]
//! ```
//!
//! Tuning flights (1001–1010) by default: this is a timing tool, not an evaluation.

mod common;

use evstream::estimate::ekf::msckf::{MsckfParams, MsckfStats, msckf_stage};
use evstream::estimate::pf::{PfParams, pf_stage};
use evstream::estimate::track::{VioInput, merge_inputs};
use evstream::estimate::vio::{PoseEstimate, VioFilter, VioParams, VioStage};
use evstream::event::TimeDelta;
use evstream::sim::flight::{Flight, FlightConfig};
use evstream::stage::Stage;

fn timed<F: VioFilter>(s: &mut VioStage<F>, inputs: &[VioInput]) -> (f64, u64) {
    let mut out: Vec<PoseEstimate> = Vec::with_capacity(inputs.len());
    let c0 = common::thread_cpu_ns();
    for packet in inputs.chunks(256) {
        s.process(packet, &mut out);
    }
    s.flush(&mut out);
    let c1 = common::thread_cpu_ns();
    let updates = s.vio_stats().updates;
    ((c1 - c0) / 1e3 / updates.max(1) as f64, updates)
}

fn print_stats(name: &str, cpu: f64, updates: u64, st: &MsckfStats) {
    println!(
        "{name:<10} cpu {cpu:8.1} µs/update  ({updates} updates; {} features used, {} gated, {} dropped; {} batches, {:.1} rows and {:.1} clone columns per batch)",
        st.features,
        st.features_gated,
        st.features_dropped,
        st.batches,
        st.rows as f64 / st.batches.max(1) as f64,
        st.columns as f64 / st.batches.max(1) as f64,
    );
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut seeds: Vec<u64> = (1001..=1003).collect();
    let mut duration = 10i64;
    let mut particles = 64usize;
    let mut i = 0;
    while i < args.len() {
        match args[i].as_str() {
            "--seeds" => {
                i += 1;
                let (a, b) = args[i].split_once('-').expect("--seeds A-B");
                seeds = (a.parse().expect("seed")..=b.parse().expect("seed")).collect();
            }
            "--duration" => {
                i += 1;
                duration = args[i].parse().expect("--duration SECONDS");
            }
            "--particles" => {
                i += 1;
                particles = args[i].parse().expect("--particles N");
            }
            a => panic!("unknown argument {a}"),
        }
        i += 1;
    }
    let (mut pf_sum, mut ms_sum) = (0.0, 0.0);
    for &seed in &seeds {
        let flight = Flight::generate(&FlightConfig {
            duration: TimeDelta::from_secs(duration),
            ..FlightConfig::new(seed)
        });
        let inputs = merge_inputs(&flight.imu, &flight.tracks);
        let cam = flight.config.camera;
        let mut pf = pf_stage(
            PfParams {
                particles,
                seed,
                ..PfParams::default()
            },
            VioParams::default(),
            cam,
            flight.initial_state(),
            flight.imu[0].t,
        )
        .unwrap();
        let (cpu, updates) = timed(&mut pf, &inputs);
        pf_sum += cpu;
        let st = pf
            .filter()
            .particle_maps()
            .and_then(|m| m.msckf())
            .map(|m| m.stats())
            .unwrap_or_default();
        print_stats(&format!("{seed} PF{particles}"), cpu, updates, &st);
        let mut ms = msckf_stage(
            MsckfParams::default(),
            VioParams::default(),
            cam,
            flight.initial_state(),
            flight.imu[0].t,
        )
        .unwrap();
        let (cpu, updates) = timed(&mut ms, &inputs);
        ms_sum += cpu;
        print_stats(&format!("{seed} MSCKF"), cpu, updates, &ms.filter().stats());
    }
    let n = seeds.len() as f64;
    println!(
        "mean over {} flights of {duration} s: PF{particles} {:.1} µs/update, MSCKF-EKF {:.1} µs/update (thread CPU, stage included)",
        seeds.len(),
        pf_sum / n,
        ms_sum / n
    );
}
