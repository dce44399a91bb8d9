//! `evstream sim`: synthetic recordings with known content.

use std::fs::File;
use std::io::BufWriter;
use std::path::PathBuf;

use clap::Subcommand;
use evstream::event::{SensorSize, TimeDelta, Timestamp};
use evstream::io::ecd::EcdWriter;
use evstream::sim::{MovingEdges, noise};

use crate::CliError;

/// Kinds of synthetic recording.
#[derive(Debug, Subcommand)]
pub(crate) enum SimCommand {
    /// Straight edges sweeping the sensor plus background-activity noise, as ECD text.
    Edges(EdgesArgs),
    /// An intrusion-monitoring episode (paper 002): hovering camera over a textured scene,
    /// intruders crossing, noise. Writes DIR/events.txt (ECD text) and DIR/labels.txt (ground
    /// truth, the `run --detections` format).
    Scene(crate::sim_scene::SceneArgs),
    /// A drone flight through the simulated warehouse (paper 000 §4.1) as an ECD directory.
    Flight(crate::sim_flight::FlightArgs),
    /// A planar range–bearing SLAM log (paper 003's settings), as JSON for `evstream slam`.
    Planar(PlanarArgs),
}

/// Options of `sim planar`.
#[derive(Debug, clap::Args)]
pub(crate) struct PlanarArgs {
    /// Paper 003 setting: 50x50 (Table 1), 100x100 (Table 2), 30x60-300m or 100x100-500m
    /// (Table 3).
    #[arg(long, default_value = "50x50", value_parser = ["50x50", "100x100", "30x60-300m", "100x100-500m"])]
    world: String,
    /// Use the consistency test's noise (paper 003 Fig. 3: σ_v 0.1 m/s, σ_γ 3°, σ_r 0.05 m, σ_θ 1°).
    #[arg(long)]
    consistency_noise: bool,
    /// Override the distance driven, m.
    #[arg(long, value_name = "M")]
    path_length: Option<f64>,
    /// Override the number of landmarks.
    #[arg(long, value_name = "N")]
    landmarks: Option<usize>,
    /// Override the control period (default 0.02 s, 50 Hz).
    #[arg(long, value_name = "S")]
    dt: Option<f64>,
    /// Override how many control steps pass between observations (default 5: 10 Hz).
    #[arg(long, value_name = "K")]
    observe_every: Option<usize>,
    /// Random seed (landmark layout and noise).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Output file (JSON).
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
}

/// Options of `sim edges`.
#[derive(Debug, clap::Args)]
pub(crate) struct EdgesArgs {
    /// Sensor size.
    #[arg(long, default_value = "346x260", value_name = "WxH")]
    sensor: SensorSize,
    /// Length of the recording, milliseconds.
    #[arg(long, default_value_t = 2000, value_name = "MS")]
    duration_ms: i64,
    /// Background-activity noise, events per second per pixel.
    #[arg(long, default_value_t = 1.0, value_name = "HZ")]
    noise_hz: f64,
    /// Random seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Output file (ECD text).
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
}

fn planar(a: PlanarArgs) -> Result<(), CliError> {
    use evstream::sim::planar::Scenario;
    let mut scenario = match a.world.as_str() {
        "100x100" => Scenario::paper_100x100(),
        "30x60-300m" => Scenario::table3_30x60(),
        "100x100-500m" => Scenario::table3_100x100(),
        _ => Scenario::paper_50x50(),
    };
    if a.consistency_noise {
        scenario = scenario.with_consistency_noise();
    }
    if let Some(l) = a.path_length {
        scenario.path_length = l;
    }
    if let Some(n) = a.landmarks {
        scenario.landmarks = n;
    }
    if let Some(dt) = a.dt {
        scenario.dt = dt;
    }
    if let Some(k) = a.observe_every {
        scenario.observe_every = k;
    }
    let log = scenario
        .generate(a.seed)
        .map_err(|e| CliError::usage(e.to_string()))?;
    std::fs::write(&a.out, log.to_json()).map_err(|e| CliError::output(&a.out, e))?;
    let observations: usize = log.steps.iter().map(|s| s.z.len()).sum();
    eprintln!(
        "{}: {} steps of {} s, {} landmarks, {} observations",
        a.out.display(),
        log.steps.len(),
        log.dt,
        log.landmarks.len(),
        observations
    );
    Ok(())
}

pub(crate) fn sim(command: SimCommand) -> Result<(), CliError> {
    match command {
        SimCommand::Planar(a) => planar(a),
        SimCommand::Flight(a) => crate::sim_flight::flight(a),
        SimCommand::Scene(a) => crate::sim_scene::scene(a),
        SimCommand::Edges(a) => {
            if a.duration_ms <= 0 || !(a.noise_hz >= 0.0 && a.noise_hz.is_finite()) {
                return Err(CliError::usage(
                    "--duration-ms must be > 0 and --noise-hz ≥ 0",
                ));
            }
            let duration = TimeDelta::from_millis(a.duration_ms);
            let signal = MovingEdges::new(a.sensor, duration, a.seed).generate();
            let labelled = noise::add_background_activity(
                &signal,
                a.sensor,
                a.noise_hz,
                Timestamp(0),
                duration,
                a.seed,
            );
            let events: Vec<_> = labelled.iter().map(|l| l.event).collect();
            let file = File::create(&a.out).map_err(|e| CliError::output(&a.out, e))?;
            let mut w = EcdWriter::new(BufWriter::new(file));
            w.write_events(&events)
                .and_then(|_| w.finish().map(drop))
                .map_err(|e| CliError::output(&a.out, e))?;
            eprintln!(
                "{}: {} events ({} signal, {} noise) on {}, {} ms",
                a.out.display(),
                events.len(),
                signal.len(),
                events.len() - signal.len(),
                a.sensor,
                a.duration_ms
            );
            Ok(())
        }
    }
}
