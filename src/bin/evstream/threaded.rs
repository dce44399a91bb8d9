//! `evstream run --queue … / --realtime`: the source on this thread, paced if asked, feeding the
//! pipeline on its own thread through an input queue with the declared backpressure policy.

use std::path::Path;
use std::sync::{Arc, Mutex};

use evstream::event::Event;
use evstream::runtime::{BatchMode, Flow, PacedReplay, PacketSink, Pipeline, QueueConfig, feed};
use evstream::stage::{Chain, LinkReport, Stage, StageStats};

use crate::CliError;
use crate::output::Output;
use crate::run::Outcome;
use crate::source::ValidatedSource;

/// The run's chain, publishing its per-stage reports after every packet so that they survive
/// the chain's thread.
struct Reporting {
    chain: Chain<Event>,
    reports: Arc<Mutex<Vec<LinkReport>>>,
}

impl Reporting {
    fn publish(&self) {
        let mut r = self.reports.lock().unwrap_or_else(|e| e.into_inner());
        self.chain.update_reports(&mut r);
    }
}

impl Stage for Reporting {
    type In = Event;
    type Out = Event;

    fn process(&mut self, input: &[Event], out: &mut Vec<Event>) {
        self.chain.process(input, out);
        self.publish();
    }

    fn flush(&mut self, out: &mut Vec<Event>) {
        self.chain.flush(out);
        self.publish();
    }

    fn stats(&self) -> StageStats {
        self.chain.stats()
    }

    fn name(&self) -> &str {
        "pipeline"
    }

    fn visit_stats(&self, visit: &mut dyn FnMut(&str, &StageStats)) {
        self.chain.visit_stats(visit);
    }
}

/// Writes and counts the pipeline's output on its thread.
struct Writer {
    output: Option<Output>,
    written: Arc<Mutex<(u64, Option<String>)>>,
    path: String,
}

impl PacketSink<Event> for Writer {
    fn packet(&mut self, items: &[Event]) -> Flow {
        let mut w = self.written.lock().unwrap_or_else(|e| e.into_inner());
        w.0 += items.len() as u64;
        if let Some(o) = self.output.as_mut()
            && let Err(e) = o.write(items)
        {
            w.1 = Some(format!("writing {}: {e}", self.path));
            return Flow::Stop;
        }
        Flow::Continue
    }

    fn finish(&mut self) {
        if let Some(o) = self.output.take()
            && let Err(e) = o.finish()
        {
            self.written.lock().unwrap_or_else(|e| e.into_inner()).1 =
                Some(format!("writing {}: {e}", self.path));
        }
    }
}

pub(crate) fn run(
    source: ValidatedSource,
    chain: Chain<Event>,
    output: Option<Output>,
    output_path: &Path,
    config: QueueConfig,
    realtime: Option<f64>,
    batcher: Option<BatchMode>,
) -> Result<Outcome, CliError> {
    if let Some(speed) = realtime
        && !(speed > 0.0 && speed.is_finite())
    {
        return Err(CliError::usage("--realtime=SPEED needs a positive speed"));
    }
    let reports = Arc::new(Mutex::new(Vec::new()));
    let written = Arc::new(Mutex::new((0u64, None)));
    let stage = Reporting {
        chain,
        reports: Arc::clone(&reports),
    };
    let open = Pipeline::input("input", config);
    let staged = match batcher {
        Some(mode) => open.batched_stage("pipeline", mode, stage),
        None => open.stage("pipeline", stage),
    };
    let running = staged
        .sink(Writer {
            output,
            written: Arc::clone(&written),
            path: output_path.display().to_string(),
        })
        .spawn();
    // Source errors are in the source's own counts; a closed pipeline reports itself below.
    let _ = feed(PacedReplay::new(source, realtime), running.sender());
    let (report, failure) = match running.finish() {
        Ok(r) => (r, None),
        Err(e) => (
            (*e.report).clone(),
            Some(format!("stage group panicked: {}", e.message)),
        ),
    };
    let links = reports.lock().unwrap_or_else(|e| e.into_inner()).clone();
    let (output_events, write_error) = written.lock().unwrap_or_else(|e| e.into_inner()).clone();
    let batcher_stats = batcher.and_then(|m| {
        report
            .groups
            .first()
            .and_then(|g| g.batcher.clone())
            .map(|s| (m.name(), s))
    });
    Ok(Outcome {
        output_events,
        links,
        queues: report.queues,
        latency: report.latency,
        batcher: batcher_stats,
        failure: failure.or(write_error),
    })
}
