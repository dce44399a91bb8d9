//! CPU time per FastSLAM step at 100 particles and 60 mapped landmarks, for `fs1`, `fs2`,
//! `hinf` and `pso-hinf` — the set-up of `benches/fastslam.rs` (`fastslam_step/<algo>/100p_60lm`:
//! paper 003's 50 × 50 m world, observations at 10 Hz, the filter warmed until every landmark
//! is mapped, then 50 steps from a clone of that state), timed by the thread's own CPU time
//! (`clock_gettime(CLOCK_THREAD_CPUTIME_ID)`) instead of wall time, so that other work on a
//! shared machine does not count (cache and memory-bandwidth contention still does). The
//! algorithms are interleaved round by round so that they see the same machine conditions.
//!
//! It also prints a fingerprint of each algorithm's estimates over whole scenario runs (five
//! scenario/filter seeds, 20 particles) and their position RMSE: two builds that print the same
//! fingerprint computed bit-identical estimates.
//!
//! ```text
//! cargo run --release --example fastslam_cpu_time [-- ROUNDS [ALGO...]]
//! ```
//!
//! With algorithm names (`fs1`, `fs2`, `hinf`, `pso-hinf`) only those are timed and no
//! fingerprint is printed (for profiling one of them).

mod common;

use evstream::estimate::fastslam::Algorithm;
use evstream::sim::planar::{Scenario, replay};

#[path = "common/fastslam_warm.rs"]
mod fastslam_warm;
use fastslam_warm::warm;

const STEPS: usize = 50;

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// FNV-1a over the bits of every estimate of whole runs, and the mean position RMSE.
fn fingerprint(algo: Algorithm) -> (u64, f64) {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut rmse = 0.0;
    let seeds = 1..=5u64;
    for seed in seeds.clone() {
        let log = Scenario::paper_50x50().generate(seed).unwrap();
        let r = replay(&log, log.filter_params(algo, 20), seed).unwrap();
        for e in &r.estimates {
            for v in e.mean.iter().chain(e.cov.iter()) {
                for b in v.to_bits().to_le_bytes() {
                    h ^= u64::from(b);
                    h = h.wrapping_mul(0x0000_0100_0000_01b3);
                }
            }
        }
        rmse += r.position_rmse(&log);
    }
    (h, rmse / seeds.count() as f64)
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let rounds: usize = args.first().map_or(40, |s| s.parse().expect("ROUNDS"));
    let only: Vec<Algorithm> = args
        .iter()
        .skip(1)
        .map(|a| Algorithm::from_name(a).expect("ALGO: fs1, fs2, hinf or pso-hinf"))
        .collect();
    let scenario = Scenario {
        dt: 0.1,
        observe_every: 1,
        ..Scenario::paper_50x50()
    };
    let log = scenario.generate(1).unwrap();
    let set: Vec<_> = Algorithm::ALL
        .iter()
        .filter(|a| only.is_empty() || only.contains(a))
        .map(|&algo| {
            let (f, start) = warm(&log, algo, 100);
            (algo, f, &log.steps[start..start + STEPS])
        })
        .collect();
    let obs: usize = set[0].2.iter().map(|s| s.z.len()).sum();
    println!(
        "100 particles, 60 mapped landmarks, {:.1} observations per step; {rounds} rounds of \
         {STEPS} steps; thread CPU time per step, ms",
        obs as f64 / STEPS as f64
    );
    let mut times: Vec<Vec<f64>> = vec![Vec::new(); set.len()];
    let mut sink = 0.0;
    for round in 0..rounds + 2 {
        for (k, (_, filter, steps)) in set.iter().enumerate() {
            let mut f = filter.clone();
            let c0 = common::thread_cpu_ns() as u64;
            for s in steps.iter() {
                f.step(&s.ud, log.dt, &s.z);
                sink += f.estimate().mean[0];
            }
            let c1 = common::thread_cpu_ns() as u64;
            // The first two rounds warm caches and allocator.
            if round >= 2 {
                times[k].push((c1 - c0) as f64 / 1e6 / STEPS as f64);
            }
        }
    }
    for ((algo, filter, steps), t) in set.iter().zip(&mut times) {
        let mut f = filter.clone();
        for s in steps.iter() {
            f.step(&s.ud, log.dt, &s.z);
        }
        let st = f.stats();
        let min = t.iter().copied().fold(f64::INFINITY, f64::min);
        println!(
            "{:<9} median {:.3} ms  min {:.3} ms  ({} resamplings, {} PSO passes in {STEPS} steps)",
            algo.name(),
            median(t),
            min,
            st.resamplings - filter.stats().resamplings,
            st.pso_iterations - filter.stats().pso_iterations,
        );
    }
    assert!(sink.is_finite());
    if !only.is_empty() {
        return;
    }
    println!("fingerprints (paper 50 × 50 m, 20 particles, seeds 1–5):");
    for algo in Algorithm::ALL {
        let (h, rmse) = fingerprint(algo);
        println!("{:<9} {h:016x}  mean pos RMSE {rmse:.4} m", algo.name());
    }
}
