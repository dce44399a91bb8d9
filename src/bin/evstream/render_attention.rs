//! `evstream render apm` and `evstream render saliency`: PNGs of what the attention stages do
//! on a recording — for APM the map Ω (paper 002 §IV-C, Fig. 4), the recent events and the recent
//! events APM lets through; for saliency sampling (paper 000 §3.5) the recent events and those
//! kept.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};

use evstream::event::{Event, EventValidator, InvalidPolicy, SensorSize, TimeDelta, Timestamp};
use evstream::filter::apm::{Apm, ApmParams};
use evstream::spec::{BuildContext, Registry};
use evstream::stage::Stage;

use crate::CliError;
use crate::input::Input;
use crate::source::ValidatedSource;

/// Options shared by the attention renders.
#[derive(Debug, clap::Args)]
pub(crate) struct CommonArgs {
    /// Recording (any format `run` reads, or a directory holding an ECD events.txt). Without
    /// it, the bundled sample.
    input: Option<PathBuf>,
    /// The PNG to write.
    #[arg(long, value_name = "FILE.png")]
    out: PathBuf,
    /// Sensor size as WxH for formats that carry none. Default: the smallest size holding
    /// every event.
    #[arg(long, value_name = "WxH")]
    sensor: Option<SensorSize>,
    /// Snapshot time, seconds on the recording's clock: events after it are not read. Default:
    /// the end of the recording.
    #[arg(long, value_name = "SECONDS", value_parser = parse_seconds)]
    at: Option<Timestamp>,
    /// Time span of the event panels, milliseconds, ending at the last event read.
    #[arg(long, default_value_t = 10, value_name = "MS")]
    window_ms: i64,
    /// Pixels per sensor pixel in the image (1..=8).
    #[arg(long, default_value_t = 2, value_name = "N")]
    scale: u32,
}

/// Options of `render apm`.
#[derive(Debug, clap::Args)]
pub(crate) struct ApmArgs {
    #[command(flatten)]
    common: CommonArgs,
    /// APM window size l (5..=40).
    #[arg(long, default_value_t = ApmParams::default().l)]
    l: u16,
    /// APM buffer size n^A (50..=500).
    #[arg(long = "n-a", default_value_t = ApmParams::default().n_a)]
    n_a: u32,
    /// APM threshold ω (0..=1).
    #[arg(long, default_value_t = ApmParams::default().omega)]
    omega: f64,
}

/// Options of `render saliency`.
#[derive(Debug, clap::Args)]
pub(crate) struct SaliencyArgs {
    #[command(flatten)]
    common: CommonArgs,
    /// The sampling pipeline, as in `run --pipeline` (e.g. `saliency(keep=0.3)`).
    #[arg(long, value_name = "SPEC", default_value = "saliency")]
    pipeline: String,
}

fn parse_seconds(text: &str) -> Result<Timestamp, String> {
    Timestamp::parse_seconds(text).map_err(|e| e.to_string())
}

const ON: [u8; 3] = [255, 70, 70];
const OFF: [u8; 3] = [70, 150, 255];
const GAP: u32 = 4;
const GAP_COLOUR: [u8; 3] = [60, 60, 60];

/// Panels side by side, each a sensor image scaled `scale` times, separated by grey gaps.
struct Panels {
    w: u32,
    h: u32,
    scale: u32,
    img_w: u32,
    rgb: Vec<u8>,
}

impl Panels {
    fn new(sensor: SensorSize, scale: u32, count: u32) -> Self {
        let (w, h) = (u32::from(sensor.width()), u32::from(sensor.height()));
        let img_w = count * w * scale + (count - 1) * GAP;
        let mut p = Panels {
            w,
            h,
            scale,
            img_w,
            rgb: vec![0; (img_w * h * scale * 3) as usize],
        };
        for panel in 1..count {
            let x0 = panel * (w * scale + GAP) - GAP;
            for y in 0..h * scale {
                for x in x0..x0 + GAP {
                    p.set(x, y, GAP_COLOUR);
                }
            }
        }
        p
    }

    fn set(&mut self, x: u32, y: u32, c: [u8; 3]) {
        let i = ((y * self.img_w + x) * 3) as usize;
        self.rgb[i..i + 3].copy_from_slice(&c);
    }

    /// Fills sensor pixel `(x, y)` of `panel`.
    fn put(&mut self, panel: u32, x: u16, y: u16, c: [u8; 3]) {
        let s = self.scale;
        let x0 = panel * (self.w * s + GAP) + u32::from(x) * s;
        for dy in 0..s {
            for dx in 0..s {
                self.set(x0 + dx, u32::from(y) * s + dy, c);
            }
        }
    }

    fn write(&self, path: &Path) -> Result<(), CliError> {
        let png = crate::png::encode(self.img_w, self.h * self.scale, &self.rgb);
        std::fs::write(path, png).map_err(|e| CliError::output(path, e))
    }
}

/// What one run over a recording saw: the events of the last window with the stage's decision.
struct Seen {
    recent: VecDeque<(Event, bool)>,
    read: u64,
    kept: u64,
}

/// Checks the common options and resolves the input and its sensor.
fn prepare(args: &CommonArgs) -> Result<(Input, SensorSize), CliError> {
    if !(1..=8).contains(&args.scale) {
        return Err(CliError::usage("--scale must be 1..=8"));
    }
    if args.window_ms <= 0 {
        return Err(CliError::usage("--window-ms must be positive"));
    }
    if args.out.extension().and_then(|e| e.to_str()) != Some("png") {
        return Err(CliError::usage(format!(
            "{}: --out must name a .png file",
            args.out.display()
        )));
    }
    let input = Input::resolve(args.input.as_deref())?;
    let (sensor, _) = input.sensor(args.sensor)?;
    Ok((input, sensor))
}

/// Feeds the recording (up to `--at`) through `stage` one event at a time, keeping the events of
/// the last `--window-ms` with the decision.
fn feed(
    args: &CommonArgs,
    input: &Input,
    sensor: SensorSize,
    stage: &mut dyn Stage<In = Event, Out = Event>,
) -> Result<Seen, CliError> {
    let window = TimeDelta::from_millis(args.window_ms);
    let reader = input.open(InvalidPolicy::Reject)?;
    let source = ValidatedSource::new(
        reader,
        EventValidator::new(sensor, InvalidPolicy::Reject),
        input.name(),
    );
    let mut seen = Seen {
        recent: VecDeque::new(),
        read: 0,
        kept: 0,
    };
    let mut out = Vec::with_capacity(1);
    'packets: for packet in source {
        let packet = packet.map_err(CliError::data)?;
        for e in &packet {
            if args.at.is_some_and(|at| e.t > at) {
                break 'packets;
            }
            out.clear();
            stage.process(std::slice::from_ref(e), &mut out);
            let kept = !out.is_empty();
            seen.recent.push_back((*e, kept));
            seen.read += 1;
            seen.kept += u64::from(kept);
            while seen
                .recent
                .front()
                .is_some_and(|(old, _)| old.t <= e.t.saturating_sub(window))
            {
                seen.recent.pop_front();
            }
        }
    }
    if seen.read == 0 {
        return Err(CliError::data(format!(
            "{}: no events to render (before --at)",
            input.name()
        )));
    }
    Ok(seen)
}

/// Draws all recent events into `all` and the kept ones into `kept`; returns (shown, kept).
fn draw_events(panels: &mut Panels, seen: &Seen, all: u32, kept: u32) -> (u64, u64) {
    let (mut shown, mut passed) = (0u64, 0u64);
    for (e, k) in &seen.recent {
        let c = if e.polarity { ON } else { OFF };
        panels.put(all, e.x, e.y, c);
        shown += 1;
        if *k {
            panels.put(kept, e.x, e.y, c);
            passed += 1;
        }
    }
    (shown, passed)
}

/// `render apm`: three panels — Ω normalised (white = 1, pixels at or above ω tinted
/// yellow), all events of the last window, and those APM passes (ON red, OFF blue).
pub(crate) fn apm(args: ApmArgs) -> Result<(), CliError> {
    let (input, sensor) = prepare(&args.common)?;
    let params = ApmParams {
        l: args.l,
        n_a: args.n_a,
        omega: args.omega,
    };
    let mut apm = Apm::new(sensor, params).map_err(|e| CliError::usage(e.to_string()))?;
    let seen = feed(&args.common, &input, sensor, &mut apm)?;
    let mut panels = Panels::new(sensor, args.common.scale, 3);
    for y in 0..sensor.height() {
        for x in 0..sensor.width() {
            let p = apm.priority(x, y);
            let v = (p * 255.0).round() as u8;
            let c = if p >= params.omega && p > 0.0 {
                [v, v, v / 3]
            } else {
                [v, v, v]
            };
            panels.put(0, x, y, c);
        }
    }
    let (shown, passed) = draw_events(&mut panels, &seen, 1, 2);
    panels.write(&args.common.out)?;
    let last_t = seen.recent.back().map_or(0.0, |(e, _)| e.t.as_secs_f64());
    println!(
        "{}: Ω at t = {last_t:.6} s after {} events (APM l = {}, n_a = {}, ω = {}: {} passed, \
         {:.1} %); max Ω = {}; last {} ms: {shown} events, {passed} passed; panels: Ω | all \
         events | events APM passes",
        args.common.out.display(),
        seen.read,
        params.l,
        params.n_a,
        params.omega,
        seen.kept,
        100.0 * seen.kept as f64 / seen.read as f64,
        apm.max_omega(),
        args.common.window_ms,
    );
    Ok(())
}

/// `render saliency`: two panels — all events of the last window and those the pipeline keeps.
pub(crate) fn saliency(args: SaliencyArgs) -> Result<(), CliError> {
    let (input, sensor) = prepare(&args.common)?;
    let mut chain = Registry::standard()
        .build_text(&args.pipeline, &BuildContext { sensor })
        .map_err(|e| CliError::usage(crate::run::spec_error(&args.pipeline, &e)))?;
    let seen = feed(&args.common, &input, sensor, &mut chain)?;
    let mut panels = Panels::new(sensor, args.common.scale, 2);
    let (shown, passed) = draw_events(&mut panels, &seen, 0, 1);
    panels.write(&args.common.out)?;
    let last_t = seen.recent.back().map_or(0.0, |(e, _)| e.t.as_secs_f64());
    println!(
        "{}: t = {last_t:.6} s after {} events ({}: {} kept, {:.1} %); last {} ms: {shown} \
         events, {passed} kept; panels: all events | events kept",
        args.common.out.display(),
        seen.read,
        args.pipeline,
        seen.kept,
        100.0 * seen.kept as f64 / seen.read as f64,
        args.common.window_ms,
    );
    Ok(())
}
