//! `evstream run --pipeline … -> intrusion [--detections FILE]`: the intrusion stage hosted so
//! that its detections leave the run beside the event chain — written as text, counted in the
//! stats JSON.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use evstream::event::{Event, SensorSize};
use evstream::features::intrusion::IntrusionFilter;
use evstream::metrics::detection::Detection;
use evstream::spec::{BuildContext, PipelineSpec, Registry};
use evstream::stage::{Chain, Stage, StageStats};
use serde::Serialize;

use crate::CliError;

/// Where detections go and what has been seen of them.
#[derive(Debug, Default)]
pub(crate) struct DetectionLog {
    writer: Option<BufWriter<File>>,
    pub(crate) path: Option<PathBuf>,
    pub(crate) reports: u64,
    pub(crate) intruders: u64,
    pub(crate) windows_with_intruders: u64,
    last_t: Option<i64>,
    pub(crate) error: Option<String>,
}

impl DetectionLog {
    fn write(&mut self, detections: &[Detection]) {
        for d in detections {
            if self.last_t != Some(d.t.0) {
                self.reports += 1;
                self.windows_with_intruders += u64::from(d.intruder.is_some());
                self.last_t = Some(d.t.0);
            }
            self.intruders += u64::from(d.intruder.is_some());
            if let Some(w) = self.writer.as_mut()
                && self.error.is_none()
                && let Err(e) = writeln!(w, "{d}")
            {
                self.error = Some(format!("writing detections: {e}"));
            }
        }
    }

    fn finish(&mut self) {
        if let Some(mut w) = self.writer.take()
            && let Err(e) = w.flush()
        {
            self.error = Some(format!("writing detections: {e}"));
        }
    }
}

/// The log, shared between the tapped stage (on whichever thread runs it) and the run.
pub(crate) type SharedLog = Arc<Mutex<DetectionLog>>;

/// The stats JSON's `detections` field.
#[derive(Debug, Serialize)]
pub(crate) struct DetectionsReport {
    /// The `--detections` file, if any.
    pub(crate) file: Option<String>,
    /// Report times (one per period of event time).
    pub(crate) reports: u64,
    /// Intruder lines, summed over report times.
    pub(crate) intruders: u64,
    /// Report times with at least one intruder.
    pub(crate) windows_with_intruders: u64,
}

impl From<&DetectionLog> for DetectionsReport {
    fn from(l: &DetectionLog) -> Self {
        DetectionsReport {
            file: l.path.as_ref().map(|p| p.display().to_string()),
            reports: l.reports,
            intruders: l.intruders,
            windows_with_intruders: l.windows_with_intruders,
        }
    }
}

/// The `intrusion` stage, passing its detections to the log after every packet.
struct Tap {
    inner: IntrusionFilter,
    log: Arc<Mutex<DetectionLog>>,
    buf: Vec<Detection>,
}

impl Tap {
    fn drain(&mut self) {
        self.inner.take_detections(&mut self.buf);
        if !self.buf.is_empty() {
            self.log
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .write(&self.buf);
            self.buf.clear();
        }
    }
}

impl Stage for Tap {
    type In = Event;
    type Out = Event;

    fn process(&mut self, input: &[Event], out: &mut Vec<Event>) {
        self.inner.process(input, out);
        self.drain();
    }

    fn flush(&mut self, out: &mut Vec<Event>) {
        self.inner.flush(out);
        self.drain();
        self.log.lock().unwrap_or_else(|e| e.into_inner()).finish();
    }

    fn stats(&self) -> StageStats {
        self.inner.stats()
    }

    fn name(&self) -> &str {
        "intrusion"
    }
}

/// Builds the pipeline. If it ends in `intrusion`, that last stage is built here, tapped so
/// that its detections reach the returned log (and `file`); `--detections` without such a
/// pipeline is a usage error.
pub(crate) fn build(
    spec: &PipelineSpec,
    registry: &Registry,
    sensor: SensorSize,
    file: Option<&Path>,
    spec_text: &str,
) -> Result<(Chain<Event>, Option<SharedLog>), CliError> {
    let ctx = BuildContext { sensor };
    let spec_err =
        |e: evstream::spec::SpecError| CliError::usage(crate::run::spec_error(spec_text, &e));
    let Some(last) = spec.stages.last().filter(|s| s.name == "intrusion") else {
        if file.is_some() {
            return Err(CliError::usage(
                "--detections needs a pipeline ending in `intrusion` (for example --pipeline intrusion)",
            ));
        }
        return Ok((registry.build(spec, &ctx).map_err(spec_err)?, None));
    };
    let prefix = PipelineSpec {
        stages: spec.stages[..spec.stages.len() - 1].to_vec(),
    };
    let mut chain = registry.build(&prefix, &ctx).map_err(spec_err)?;
    let params = registry
        .read_params(last, evstream::features::intrusion_params)
        .map_err(spec_err)?;
    let inner = IntrusionFilter::new(sensor, params)
        .map_err(|e| CliError::usage(format!("intrusion: {e}")))?;
    let mut log = DetectionLog::default();
    if let Some(path) = file {
        let f = File::create(path).map_err(|e| CliError::output(path, e))?;
        log.writer = Some(BufWriter::new(f));
        log.path = Some(path.to_path_buf());
    }
    let log = Arc::new(Mutex::new(log));
    chain.push(
        last.name.clone(),
        Box::new(Tap {
            inner,
            log: Arc::clone(&log),
            buf: Vec::new(),
        }),
    );
    Ok((chain, Some(log)))
}
