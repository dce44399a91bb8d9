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

pub(crate) fn sim(command: SimCommand) -> Result<(), CliError> {
    match command {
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
