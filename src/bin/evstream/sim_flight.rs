//! `evstream sim flight --seed S --out DIR`: a simulated warehouse flight written in the ECD
//! directory layout — `events.txt` (the simulated DVS), `imu.txt`, `calib.txt`,
//! `groundtruth.txt` — plus `tracks.txt`, the feature-level tracks of the same flight
//! (`t[s] id x y`), which `evstream run DIR --pipeline vio` uses.

use std::fs::{self, File};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use evstream::event::TimeDelta;
use evstream::io::ecd::{Calibration, EcdWriter, write_imu, write_poses};
use evstream::io::tracks::write_tracks;
use evstream::sim::flight::{Flight, FlightConfig};

use crate::CliError;

/// Options of `sim flight`.
#[derive(Debug, clap::Args)]
pub(crate) struct FlightArgs {
    /// Seed of the flight (trajectory, IMU noise, tracks, events).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Output directory (created if needed).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Length of the flight, seconds.
    #[arg(long, default_value_t = 10.0, value_name = "S")]
    duration_s: f64,
    /// Seed of the warehouse layout.
    #[arg(long, default_value_t = 0)]
    warehouse_seed: u64,
    /// Skip the event simulation (write an empty events.txt): tracks, IMU and ground truth only.
    #[arg(long)]
    no_events: bool,
}

fn write_file(
    path: &Path,
    f: impl FnOnce(&mut BufWriter<File>) -> std::io::Result<()>,
) -> Result<(), CliError> {
    let file = File::create(path).map_err(|e| CliError::output(path, e))?;
    let mut w = BufWriter::new(file);
    f(&mut w)
        .and_then(|_| w.flush())
        .map_err(|e| CliError::output(path, e))
}

pub(crate) fn flight(a: FlightArgs) -> Result<(), CliError> {
    if !(a.duration_s > 0.0 && a.duration_s <= 3600.0) {
        return Err(CliError::usage("--duration-s must be in (0, 3600]"));
    }
    fs::create_dir_all(&a.out).map_err(|e| CliError::output(&a.out, e))?;
    let config = FlightConfig {
        duration: TimeDelta::from_secs_f64(a.duration_s).unwrap_or(TimeDelta::from_secs(10)),
        warehouse_seed: a.warehouse_seed,
        ..FlightConfig::new(a.seed)
    };
    let flight = Flight::generate(&config);
    let cam = config.camera;
    let calib = Calibration {
        fx: cam.fx,
        fy: cam.fy,
        cx: cam.cx,
        cy: cam.cy,
        distortion: cam.distortion,
    };
    write_file(&a.out.join("calib.txt"), |w| calib.write(w))?;
    write_file(&a.out.join("imu.txt"), |w| write_imu(w, &flight.imu))?;
    write_file(&a.out.join("groundtruth.txt"), |w| {
        write_poses(w, &flight.groundtruth)
    })?;
    write_file(&a.out.join("tracks.txt"), |w| {
        write_tracks(w, &flight.tracks)
    })?;
    let events = if a.no_events {
        Vec::new()
    } else {
        flight.events()
    };
    let path = a.out.join("events.txt");
    let file = File::create(&path).map_err(|e| CliError::output(&path, e))?;
    let mut w = EcdWriter::new(BufWriter::new(file));
    w.write_events(&events)
        .and_then(|_| w.finish())
        .and_then(|mut b| b.flush())
        .map_err(|e| CliError::output(&path, e))?;
    eprintln!(
        "{}: flight {} ({} s, warehouse {}): {} events on 240x180, {} IMU samples, {} track updates \
         ({} tracks), {} ground-truth poses",
        a.out.display(),
        a.seed,
        a.duration_s,
        a.warehouse_seed,
        events.len(),
        flight.imu.len(),
        flight.tracks.len(),
        flight.track_landmarks.len(),
        flight.groundtruth.len()
    );
    Ok(())
}
