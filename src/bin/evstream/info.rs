//! `evstream info`: what a recording holds.

use std::path::PathBuf;

use evstream::event::{InvalidPolicy, SensorSize, Timestamp};
use evstream::io::Packet;
use serde::Serialize;

use crate::CliError;
use crate::input::Input;

/// Options of `info`.
#[derive(Debug, clap::Args)]
pub(crate) struct InfoArgs {
    /// Recording to describe (AEDAT4, EVT 2.0/3.0 RAW, DAT, CSV, ECD text, or a directory
    /// holding an ECD `events.txt`). Without it, the bundled sample.
    pub(crate) input: Option<PathBuf>,
    /// Sensor size as WxH for formats that carry none; otherwise the smallest size holding every
    /// event is reported.
    #[arg(long, value_name = "WxH")]
    pub(crate) sensor: Option<SensorSize>,
    /// Print JSON instead of text.
    #[arg(long)]
    pub(crate) json: bool,
}

#[derive(Debug, Serialize)]
struct Info {
    input: String,
    format: &'static str,
    sensor: String,
    sensor_source: &'static str,
    events: u64,
    first_t_s: Option<f64>,
    last_t_s: Option<f64>,
    duration_s: f64,
    mean_rate_ev_per_s: f64,
    on_events: u64,
    off_events: u64,
    on_fraction: f64,
    out_of_order_events: u64,
    imu_samples: u64,
    triggers: u64,
    frames: u64,
}

pub(crate) fn info(args: InfoArgs) -> Result<(), CliError> {
    let input = Input::resolve(args.input.as_deref())?;
    let (sensor, source) = input.sensor(args.sensor)?;
    let mut reader = input.open(InvalidPolicy::Reject)?;
    let (mut events, mut on, mut backwards) = (0u64, 0u64, 0u64);
    let (mut first, mut last): (Option<Timestamp>, Timestamp) = (None, Timestamp::MIN);
    let format = reader.format().name();
    let (mut imu, mut triggers, mut frames) = (0u64, 0u64, 0u64);
    let mut packet = Packet::new();
    loop {
        let more = reader
            .read_packet(&mut packet)
            .map_err(|e| CliError::data(format!("{}: {e}", input.name())))?;
        if !more {
            break;
        }
        imu += packet.imu.len() as u64;
        triggers += packet.triggers.len() as u64;
        frames += packet.frames.len() as u64;
        let n = packet.events.len();
        for e in &packet.events {
            first.get_or_insert(e.t);
            backwards += u64::from(e.t < last);
            last = last.max(e.t);
            on += u64::from(e.polarity);
        }
        events += n as u64;
    }
    let duration_s = first.map_or(0.0, |f| (last - f).as_secs_f64());
    let info = Info {
        input: input.name(),
        format,
        sensor: sensor.to_string(),
        sensor_source: source.describe(),
        events,
        first_t_s: first.map(Timestamp::as_secs_f64),
        last_t_s: first.map(|_| last.as_secs_f64()),
        duration_s,
        mean_rate_ev_per_s: if duration_s > 0.0 {
            events as f64 / duration_s
        } else {
            0.0
        },
        on_events: on,
        off_events: events - on,
        on_fraction: if events > 0 {
            on as f64 / events as f64
        } else {
            0.0
        },
        out_of_order_events: backwards,
        imu_samples: imu,
        triggers,
        frames,
    };
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&info).expect("info serialises")
        );
        return Ok(());
    }
    println!("input:     {}", info.input);
    println!("format:    {}", info.format);
    println!("sensor:    {} ({})", info.sensor, info.sensor_source);
    println!("events:    {}", info.events);
    match first {
        Some(f) => println!("duration:  {:.6} s ({f} .. {last} s)", duration_s),
        None => println!("duration:  0 s (no events)"),
    }
    println!("rate:      {:.3} M ev/s", info.mean_rate_ev_per_s / 1e6);
    println!(
        "polarity:  ON {} ({:.1}%), OFF {} ({:.1}%)",
        info.on_events,
        100.0 * info.on_fraction,
        info.off_events,
        100.0 * (1.0 - info.on_fraction) * f64::from(u8::from(events > 0))
    );
    if imu + triggers + frames > 0 {
        println!("other:     {imu} IMU samples, {triggers} triggers, {frames} frames");
    }
    if backwards > 0 {
        println!("order:     {backwards} events earlier than their predecessor");
    }
    Ok(())
}
