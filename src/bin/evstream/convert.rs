//! `evstream convert`: one recording format to another.

use std::path::PathBuf;
use std::time::Instant;

use evstream::event::{InvalidPolicy, SensorSize};
use evstream::io::aedat4::Compression;
use evstream::io::{Format, Packet};
use indicatif::{ProgressBar, ProgressStyle};

use crate::CliError;
use crate::input::Input;
use crate::output::Output;

/// Options of `convert`.
#[derive(Debug, clap::Args)]
pub(crate) struct ConvertArgs {
    /// Recording to read (any format `run` reads).
    pub(crate) input: PathBuf,
    /// File to write; its extension chooses the format: .txt (ECD text), .csv, .raw (EVT 2.0),
    /// .aedat4 (AEDAT 4.0, with the input's IMU samples when it has any).
    pub(crate) output: PathBuf,
    /// Sensor size as WxH, for formats that carry none. Default: the input's header, else the
    /// smallest size holding every event.
    #[arg(long, value_name = "WxH")]
    pub(crate) sensor: Option<SensorSize>,
    /// Skip and count malformed lines and events off the sensor instead of stopping.
    #[arg(long)]
    pub(crate) skip_invalid: bool,
    /// Compression of AEDAT4 packets: lz4 (dv-processing's default), zstd or none.
    #[arg(long, default_value = "lz4", value_name = "lz4|zstd|none")]
    pub(crate) compression: String,
    /// No progress bar and no summary line (errors are still reported).
    #[arg(long, short)]
    pub(crate) quiet: bool,
}

pub(crate) fn convert(args: ConvertArgs) -> Result<(), CliError> {
    let input = Input::resolve(Some(&args.input))?;
    let policy = if args.skip_invalid {
        InvalidPolicy::Skip
    } else {
        InvalidPolicy::Reject
    };
    let compression = match args.compression.as_str() {
        "lz4" => Compression::Lz4,
        "zstd" => Compression::Zstd,
        "none" => Compression::None,
        other => {
            return Err(CliError::usage(format!(
                "--compression {other}: expected lz4, zstd or none"
            )));
        }
    };
    let (sensor, _) = input.sensor(args.sensor)?;
    let mut reader = input.open(policy)?;
    let with_imu = reader.format() == Format::Aedat4;
    let mut output = Output::create(&args.output, sensor, with_imu, compression)?;
    let total = input.len();
    let bar = if args.quiet {
        ProgressBar::hidden()
    } else {
        let bar = ProgressBar::new(total);
        bar.set_style(
            ProgressStyle::with_template(
                "{spinner} [{elapsed_precise}] {wide_bar} {bytes}/{total_bytes} ({eta}) {msg}",
            )
            .expect("valid template"),
        );
        bar
    };
    // Only coordinates are checked (every writer needs them on the sensor): a conversion keeps
    // the recording's time order as it is.
    let mut outside = 0u64;
    let started = Instant::now();
    let (mut packet, mut valid) = (Packet::new(), Vec::new());
    let (mut events, mut imu, mut dropped_imu) = (0u64, 0u64, 0u64);
    let mut failure = None;
    loop {
        let more = match reader.read_packet(&mut packet) {
            Ok(more) => more,
            Err(e) => {
                failure = Some(format!("{}: {e}", input.name()));
                false
            }
        };
        valid.clear();
        for (i, e) in packet.events.iter().enumerate() {
            if sensor.contains(e.x, e.y) {
                valid.push(*e);
            } else if policy == InvalidPolicy::Skip {
                outside += 1;
            } else {
                failure.get_or_insert(format!(
                    "{}: event {}: pixel ({}, {}) is outside the {sensor} sensor",
                    input.name(),
                    events + i as u64,
                    e.x,
                    e.y
                ));
                break;
            }
        }
        let io = |e| CliError::output(&args.output, e);
        output.write(&valid).map_err(io)?;
        if output.write_imu(&packet.imu).map_err(io)? {
            imu += packet.imu.len() as u64;
        } else {
            dropped_imu += packet.imu.len() as u64;
        }
        events += valid.len() as u64;
        bar.set_position(reader.bytes_read().min(total));
        bar.set_message(format!("{events} events"));
        if failure.is_some() || !more {
            break;
        }
    }
    output
        .finish()
        .map_err(|e| CliError::output(&args.output, e))?;
    bar.finish_and_clear();
    if !args.quiet {
        eprintln!(
            "{} ({}) -> {}: {events} events{}{}{} in {:.3} s",
            input.name(),
            reader.format(),
            args.output.display(),
            if imu > 0 {
                format!(", {imu} IMU samples")
            } else {
                String::new()
            },
            if dropped_imu > 0 {
                format!(" ({dropped_imu} IMU samples not written: the output format holds none)")
            } else {
                String::new()
            },
            if outside + reader.skipped_lines() > 0 {
                format!(
                    " ({} malformed lines and {outside} events off the sensor skipped)",
                    reader.skipped_lines(),
                )
            } else {
                String::new()
            },
            started.elapsed().as_secs_f64()
        );
    }
    match failure {
        Some(msg) => Err(CliError::data(msg)),
        None => Ok(()),
    }
}
