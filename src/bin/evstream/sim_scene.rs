//! `evstream sim scene`: a synthetic intrusion-monitoring episode with ground truth.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::PathBuf;

use evstream::event::{SensorSize, TimeDelta};
use evstream::io::ecd::EcdWriter;
use evstream::sim::SceneParams;

use crate::CliError;

/// Options of `sim scene`.
#[derive(Debug, clap::Args)]
pub(crate) struct SceneArgs {
    /// Random seed; odd seeds have one intruder and even seeds none (unless --intruders).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Output directory (created): events.txt and labels.txt.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Number of intruders (default: 1 for odd seeds, 0 for even).
    #[arg(long, value_name = "N")]
    intruders: Option<usize>,
    /// Sensor size.
    #[arg(long, default_value = "346x260", value_name = "WxH")]
    sensor: SensorSize,
    /// Length of the episode, milliseconds.
    #[arg(long, default_value_t = 3000, value_name = "MS")]
    duration_ms: i64,
    /// Background-activity noise, events per second per pixel.
    #[arg(long, default_value_t = 0.3, value_name = "HZ")]
    noise_hz: f64,
}

pub(crate) fn scene(a: SceneArgs) -> Result<(), CliError> {
    if a.duration_ms <= 0 || !(a.noise_hz >= 0.0 && a.noise_hz.is_finite()) {
        return Err(CliError::usage(
            "--duration-ms must be > 0 and --noise-hz ≥ 0",
        ));
    }
    let base = SceneParams::episode(a.seed);
    let params = SceneParams {
        sensor: a.sensor,
        duration: TimeDelta::from_millis(a.duration_ms),
        intruders: a.intruders.unwrap_or(base.intruders),
        noise_hz: a.noise_hz,
        intruder_height: base.intruder_height * f64::from(a.sensor.height()) / 260.0,
        ..base
    };
    let episode = params.generate();
    std::fs::create_dir_all(&a.out).map_err(|e| CliError::output(&a.out, e))?;
    let events_path = a.out.join("events.txt");
    let file = File::create(&events_path).map_err(|e| CliError::output(&events_path, e))?;
    let mut w = EcdWriter::new(BufWriter::new(file));
    w.write_events(&episode.events)
        .and_then(|_| w.finish().and_then(|mut b| b.flush()))
        .map_err(|e| CliError::output(&events_path, e))?;
    let labels_path = a.out.join("labels.txt");
    let mut text = String::new();
    for d in &episode.labels {
        text.push_str(&d.to_string());
        text.push('\n');
    }
    std::fs::write(&labels_path, text).map_err(|e| CliError::output(&labels_path, e))?;
    let with = episode
        .labels
        .iter()
        .filter(|d| d.intruder.is_some())
        .count();
    eprintln!(
        "{}: {} events on {}, {} ms, {} intruder(s); {} label lines ({} with an intruder)",
        a.out.display(),
        episode.events.len(),
        a.sensor,
        a.duration_ms,
        params.intruders,
        episode.labels.len(),
        with
    );
    Ok(())
}
