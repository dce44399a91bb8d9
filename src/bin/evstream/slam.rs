//! `evstream slam`: FastSLAM over a planar range–bearing log. Scripts outside the project use
//! its flags and its JSON line: fields are only ever added, never renamed or reshaped.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::PathBuf;
use std::time::Instant;

use evstream::estimate::fastslam::{Algorithm, LandmarkUpdate};
use evstream::sim::planar::{PlanarLog, replay};
use serde::Serialize;

use crate::CliError;

/// Options of `slam`.
#[derive(Debug, clap::Args)]
pub(crate) struct SlamArgs {
    /// The log (JSON: `dt`, `Q_filter`, `R_filter`, `steps` with `ud`, `z`, `x_true`).
    log: PathBuf,
    /// Which filter: fs1 (FastSLAM 1.0), fs2 (2.0), hinf (2.0 with H∞ landmarks), pso-hinf
    /// (2.0 with H∞ landmarks and PSO/GA sampling, paper 003).
    #[arg(long, value_parser = ["fs1", "fs2", "hinf", "pso-hinf"])]
    algo: String,
    /// Number of particles.
    #[arg(long, default_value_t = 100)]
    particles: usize,
    /// Seed of the filter's random numbers.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Write the estimated and true trajectories as CSV
    /// (`t,x,y,yaw,x_true,y_true,yaw_true`, the initial state first).
    #[arg(long, value_name = "FILE")]
    trajectory: Option<PathBuf>,
    /// H∞ attenuation level γ in metres (θ = γ⁻²) for hinf and pso-hinf.
    #[arg(long)]
    gamma: Option<f64>,
}

#[derive(Debug, Serialize)]
struct SlamReport {
    /// Position RMSE over all states including the initial one, m.
    pos_rmse: f64,
    /// Heading RMSE over all states including the initial one, degrees.
    yaw_rmse_deg: f64,
    /// Steps in the log.
    steps: usize,
    /// Wall time of the filter alone (reading the log excluded), s.
    wall_s: f64,
    /// `wall_s / steps`, µs.
    us_per_step: f64,
    algo: &'static str,
    particles: usize,
    seed: u64,
    log: String,
    /// Position RMSE of the log's dead reckoning over the same states, if recorded.
    dead_reckoning_rmse: Option<f64>,
    /// Distance between the final estimate and the final true position, m.
    final_pos_error: f64,
    /// Mean NEES of the pose over the states where it is defined.
    mean_nees: Option<f64>,
    landmarks_mapped: usize,
    observations: u64,
    resamplings: u64,
    hinf_updates: u64,
    hinf_fallbacks: u64,
    pso_iterations: u64,
    pso_replacements: u64,
    degenerate: u64,
    evstream_version: &'static str,
}

pub(crate) fn slam(args: SlamArgs) -> Result<(), CliError> {
    let algorithm = Algorithm::from_name(&args.algo)
        .ok_or_else(|| CliError::usage(format!("unknown --algo {}", args.algo)))?;
    if args.particles == 0 {
        return Err(CliError::usage("--particles must be >= 1"));
    }
    let text = std::fs::read(&args.log).map_err(|e| CliError::input(&args.log, e))?;
    let log = PlanarLog::from_json(&text)
        .map_err(|e| CliError::data(format!("{}: {e}", args.log.display())))?;
    let mut params = log.filter_params(algorithm, args.particles);
    if let (Some(gamma), LandmarkUpdate::HInf(h)) = (args.gamma, &mut params.landmark_update) {
        h.gamma = gamma;
    }
    params
        .validate()
        .map_err(|e| CliError::usage(e.to_string()))?;
    let start = Instant::now();
    let run = replay(&log, params, args.seed).map_err(|e| CliError::usage(e.to_string()))?;
    let wall_s = start.elapsed().as_secs_f64();
    let truth = log.truth();
    let dead_reckoning_rmse = log.dead_reckoning_rmse();
    let nees: Vec<f64> = run.nees(&log).into_iter().flatten().collect();
    let last = run
        .estimates
        .last()
        .expect("the initial state is always there");
    let stats = run.stats();
    if let Some(path) = &args.trajectory {
        let file = File::create(path).map_err(|e| CliError::output(path, e))?;
        let mut w = BufWriter::new(file);
        let times = std::iter::once(0.0).chain(log.steps.iter().map(|s| s.t));
        let write = |w: &mut BufWriter<File>| -> std::io::Result<()> {
            writeln!(w, "t,x,y,yaw,x_true,y_true,yaw_true")?;
            for ((t, e), x) in times.zip(&run.estimates).zip(&truth) {
                writeln!(
                    w,
                    "{t},{},{},{},{},{},{}",
                    e.mean[0], e.mean[1], e.mean[2], x[0], x[1], x[2]
                )?;
            }
            w.flush()
        };
        write(&mut w).map_err(|e| CliError::output(path, e))?;
    }
    let best = &run.filter.particles()[run.filter.best_particle()];
    let report = SlamReport {
        pos_rmse: run.position_rmse(&log),
        yaw_rmse_deg: run.yaw_rmse(&log).to_degrees(),
        steps: log.steps.len(),
        wall_s,
        us_per_step: wall_s * 1e6 / log.steps.len().max(1) as f64,
        algo: algorithm.name(),
        particles: args.particles,
        seed: args.seed,
        log: args.log.display().to_string(),
        dead_reckoning_rmse,
        final_pos_error: (last.mean.xy() - truth[truth.len() - 1].xy()).norm(),
        mean_nees: (!nees.is_empty()).then(|| nees.iter().sum::<f64>() / nees.len() as f64),
        landmarks_mapped: best.map.len(),
        observations: stats.observations,
        resamplings: stats.resamplings,
        hinf_updates: stats.hinf_updates,
        hinf_fallbacks: stats.hinf_fallbacks,
        pso_iterations: stats.pso_iterations,
        pso_replacements: stats.pso_replacements,
        degenerate: stats.degenerate,
        evstream_version: env!("CARGO_PKG_VERSION"),
    };
    println!(
        "{}",
        serde_json::to_string(&report).expect("the report serialises")
    );
    Ok(())
}
