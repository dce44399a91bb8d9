//! `evstream render detections`: runs the intrusion-monitoring pipeline over a recording and
//! draws, over the events of one report window, the feature tracks, the clusters, the reported
//! intruders and (optionally) the ground truth, to PNG.

use std::path::PathBuf;

use evstream::event::{EventValidator, InvalidPolicy, SensorSize, Timestamp};
use evstream::features::intrusion::{IntrusionMonitor, IntrusionParams};
use evstream::metrics::detection::{Detection, parse_detections};
use evstream::spec::{Registry, parse};

use crate::CliError;
use crate::input::Input;
use crate::png;
use crate::source::ValidatedSource;

/// Options of `render detections`.
#[derive(Debug, clap::Args)]
pub(crate) struct DetectionsArgs {
    /// Recording (ECD text or a directory holding events.txt); default the bundled sample.
    input: Option<PathBuf>,
    /// PNG to write.
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
    /// Sensor size as WxH (default: the smallest holding every event).
    #[arg(long, value_name = "WxH")]
    sensor: Option<SensorSize>,
    /// The `intrusion` stage with its parameters, as in `run --pipeline` (default `intrusion`).
    #[arg(long, value_name = "SPEC", default_value = "intrusion")]
    pipeline: String,
    /// Report time to draw, seconds (default: the last report with an intruder, else the last).
    #[arg(long, value_name = "S")]
    at: Option<f64>,
    /// Ground truth to draw (the `sim scene` labels.txt format).
    #[arg(long, value_name = "FILE")]
    labels: Option<PathBuf>,
    /// Pixels per sensor pixel.
    #[arg(long, default_value_t = 2, value_name = "N")]
    scale: u32,
}

struct Canvas {
    w: usize,
    h: usize,
    scale: usize,
    rgb: Vec<u8>,
}

impl Canvas {
    fn put(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as usize) < self.w && (y as usize) < self.h {
            let i = (y as usize * self.w + x as usize) * 3;
            self.rgb[i..i + 3].copy_from_slice(&c);
        }
    }

    /// A sensor pixel, filled.
    fn pixel(&mut self, x: u16, y: u16, c: [u8; 3]) {
        let s = self.scale as i64;
        for dy in 0..s {
            for dx in 0..s {
                self.put(i64::from(x) * s + dx, i64::from(y) * s + dy, c);
            }
        }
    }

    fn line(&mut self, a: (f64, f64), b: (f64, f64), c: [u8; 3]) {
        let s = self.scale as f64;
        let (x0, y0, x1, y1) = (a.0 * s, a.1 * s, b.0 * s, b.1 * s);
        let n = (x1 - x0).abs().max((y1 - y0).abs()).ceil().max(1.0) as usize;
        for k in 0..=n {
            let f = k as f64 / n as f64;
            self.put((x0 + f * (x1 - x0)) as i64, (y0 + f * (y1 - y0)) as i64, c);
        }
    }

    /// A box given by centre and size in sensor pixels.
    fn rect(&mut self, cx: f64, cy: f64, w: f64, h: f64, c: [u8; 3]) {
        let (x0, y0, x1, y1) = (cx - w / 2.0, cy - h / 2.0, cx + w / 2.0, cy + h / 2.0);
        self.line((x0, y0), (x1, y0), c);
        self.line((x1, y0), (x1, y1), c);
        self.line((x1, y1), (x0, y1), c);
        self.line((x0, y1), (x0, y0), c);
    }
}

/// `render detections`.
pub(crate) fn detections(a: DetectionsArgs) -> Result<(), CliError> {
    let input = Input::resolve(a.input.as_deref())?;
    let (sensor, _) = input.sensor(a.sensor)?;
    let spec =
        parse(&a.pipeline).map_err(|e| CliError::usage(crate::run::spec_error(&a.pipeline, &e)))?;
    let stage = match spec.stages.as_slice() {
        [s] if s.name == "intrusion" => s,
        _ => {
            return Err(CliError::usage(
                "--pipeline must be the `intrusion` stage (with parameters)",
            ));
        }
    };
    let params: IntrusionParams = Registry::standard()
        .read_params(stage, evstream::features::intrusion_params)
        .map_err(|e| CliError::usage(crate::run::spec_error(&a.pipeline, &e)))?;
    let labels = match &a.labels {
        None => Vec::new(),
        Some(p) => {
            let text = std::fs::read_to_string(p).map_err(|e| CliError::input(p, e))?;
            parse_detections(&text).map_err(|e| CliError::data(format!("{}: {e}", p.display())))?
        }
    };
    // Read everything (renders are of recordings that fit in memory).
    let reader = input.open(InvalidPolicy::Reject)?;
    let source = ValidatedSource::new(
        reader,
        EventValidator::new(sensor, InvalidPolicy::Reject),
        input.name(),
    );
    let mut events = Vec::new();
    for packet in source {
        events.extend(packet.map_err(CliError::data)?);
    }
    let mk = || IntrusionMonitor::new(sensor, params).map_err(|e| CliError::usage(e.to_string()));
    // First pass: the report times (to choose --at).
    let mut reports = Vec::new();
    {
        let mut m = mk()?;
        for e in &events {
            m.step(e, &mut reports);
        }
        evstream::stage::Stage::flush(&mut m, &mut reports);
    }
    let at = match a.at {
        Some(s) => {
            Timestamp::from_secs_f64(s).ok_or_else(|| CliError::usage("--at: not a time"))?
        }
        None => reports
            .iter()
            .rev()
            .find(|d| d.intruder.is_some())
            .or(reports.last())
            .map_or(Timestamp(0), |d| d.t),
    };
    let period = if params.period.as_micros() > 0 {
        params.period.as_micros()
    } else {
        100_000
    };
    let from = Timestamp(at.0 - period);
    // Second pass up to `at`, collecting the window's events and track updates.
    let mut m = mk()?;
    let mut sink: Vec<Detection> = Vec::new();
    let mut tracks: std::collections::BTreeMap<u32, Vec<(f64, f64)>> = Default::default();
    let mut window = Vec::new();
    for e in events.iter().take_while(|e| e.t < at) {
        let step = m.step(e, &mut sink);
        if e.t >= from {
            window.push(*e);
        }
        if let Some(u) = step.track
            && u.t.0 >= at.0 - 3 * period
        {
            tracks.entry(u.id).or_default().push((u.x, u.y));
        }
    }
    let scale = a.scale.clamp(1, 16) as usize;
    let (w, h) = (
        usize::from(sensor.width()) * scale,
        usize::from(sensor.height()) * scale,
    );
    let mut canvas = Canvas {
        w,
        h,
        scale,
        rgb: vec![40; w * h * 3],
    };
    for e in &window {
        canvas.pixel(
            e.x,
            e.y,
            if e.polarity {
                [230, 70, 60]
            } else {
                [70, 120, 240]
            },
        );
    }
    for points in tracks.values() {
        for p in points.windows(2) {
            canvas.line(p[0], p[1], [60, 230, 90]);
        }
        if let Some(&last) = points.last() {
            canvas.rect(last.0, last.1, 2.0, 2.0, [60, 230, 90]);
        }
    }
    for (_, c) in m.clusters().clusters() {
        let (x0, y0, x1, y1) = c.bbox();
        let (cw, ch) = (f64::from(x1 - x0) + 1.0, f64::from(y1 - y0) + 1.0);
        canvas.rect(
            f64::from(x0) + cw / 2.0 - 0.5,
            f64::from(y0) + ch / 2.0 - 0.5,
            cw,
            ch,
            [220, 210, 60],
        );
    }
    for d in labels.iter().filter(|d| d.t == at) {
        if let Some(i) = d.intruder {
            canvas.rect(i.cx, i.cy, i.w, i.h, [60, 220, 230]);
        }
    }
    let mut intruders = 0;
    for d in reports.iter().filter(|d| d.t == at) {
        if let Some(i) = d.intruder {
            intruders += 1;
            canvas.rect(i.cx, i.cy, i.w + 2.0, i.h + 2.0, [240, 60, 240]);
            canvas.line((i.cx - 3.0, i.cy), (i.cx + 3.0, i.cy), [240, 60, 240]);
            canvas.line((i.cx, i.cy - 3.0), (i.cx, i.cy + 3.0), [240, 60, 240]);
        }
    }
    let png = png::encode(w as u32, h as u32, &canvas.rgb);
    std::fs::write(&a.out, png).map_err(|e| CliError::output(&a.out, e))?;
    eprintln!(
        "{}: window {:.3}–{:.3} s: {} events, {} feature tracks, {} clusters, {} intruder(s)",
        a.out.display(),
        from.as_secs_f64(),
        at.as_secs_f64(),
        window.len(),
        tracks.len(),
        m.clusters().clusters().count(),
        intruders
    );
    Ok(())
}
