//! `evstream run`: a pipeline over a recording.

use std::path::{Path, PathBuf};
use std::time::Instant;

use evstream::event::{Event, EventValidator, InvalidPolicy, SensorSize};
use evstream::runtime::{
    BatchMode, BatcherStats, LatencyHistogram, LatencySummary, QueueConfig, QueueStats,
};
use evstream::spec::{self, DEFAULT_PIPELINE, Registry};
use evstream::stage::{Chain, LinkReport, Stage};

use crate::CliError;
use crate::detections;
use crate::input::Input;
use crate::output::Output;
use crate::source::ValidatedSource;
use crate::stats::{BatcherReport, LatencyReport, QueueReport, RunStats, Skipped, StageReport};
use crate::threaded;

/// Options of `run`.
#[derive(Debug, clap::Args)]
pub(crate) struct RunArgs {
    /// Recording to process: AEDAT 4.0 (.aedat4), Prophesee EVT 2.0/3.0 (.raw) or DAT (.dat),
    /// CSV (.csv), ECD text (.txt) or a directory holding an ECD `events.txt` (the format is
    /// detected from the content). Without it, the bundled sample (ECD shapes_rotation, 20 000
    /// events) is processed.
    pub(crate) input: Option<PathBuf>,
    /// Sensor size as WxH. Default: the file's header (AEDAT4, RAW, DAT), else the smallest size
    /// holding every event (CSV, ECD text).
    #[arg(long, value_name = "WxH")]
    pub(crate) sensor: Option<SensorSize>,
    /// Pipeline spec: stages joined by `->` or `,`, each `name` or `name(key=value, …)`
    /// (`evstream stages` lists them). Default: `baf`.
    #[arg(long, value_name = "SPEC")]
    pub(crate) pipeline: Option<String>,
    /// Write the events leaving the pipeline, in the format the extension names: `.txt` ECD
    /// text, `.csv` CSV, `.raw` Prophesee EVT 2.0, `.aedat4` AEDAT 4.0.
    #[arg(long, value_name = "FILE")]
    pub(crate) output: Option<PathBuf>,
    /// Write run statistics as JSON to FILE, or to standard output with `-`.
    #[arg(long, value_name = "FILE|-")]
    pub(crate) stats_json: Option<String>,
    /// Skip and count malformed lines, events outside the sensor and events earlier than their
    /// predecessor, instead of stopping at the first.
    #[arg(long)]
    pub(crate) skip_invalid: bool,
    /// Events per packet handed to the pipeline.
    #[arg(long, default_value_t = 4096, value_name = "N")]
    pub(crate) packet: usize,
    /// Replay the recording at its own pace (`--realtime`), or SPEED times faster
    /// (`--realtime=2`), from a source thread into the pipeline's input queue.
    #[arg(long, value_name = "SPEED", num_args = 0..=1, require_equals = true, default_missing_value = "1")]
    pub(crate) realtime: Option<f64>,
    /// Put the pipeline on its own thread behind an input queue with this policy and capacity
    /// (events): block:N, drop_newest:N, drop_oldest:N, thin:KEEP:N or thin:1/K:N. Default with
    /// --realtime: block:1048576.
    #[arg(long, value_name = "POLICY:CAPACITY")]
    pub(crate) queue: Option<QueueConfig>,
    /// Re-packetise the input before the pipeline: `asap` (the published ASAP AUTO scheme),
    /// `auto` (evstream's utilisation controller: thins only under overload), `time:10ms`
    /// (packets of one period) or `size:5000` (packets of N events). Runs the pipeline on its own
    /// thread, like --queue.
    #[arg(long, value_name = "MODE")]
    pub(crate) batcher: Option<BatchMode>,
    /// With `--pipeline vio`: write the estimated trajectory here in TUM format
    /// (`t x y z qx qy qz qw`, t in seconds).
    #[arg(long, value_name = "FILE")]
    pub(crate) trajectory: Option<PathBuf>,
    /// Write the intruder decisions of a pipeline ending in `intrusion` as text: every 100 ms
    /// of event time one line `t[s] track_id cx cy w h` per reported intruder, or `t none`.
    #[arg(long, value_name = "FILE")]
    pub(crate) detections: Option<PathBuf>,
}

pub(crate) fn run(args: RunArgs) -> Result<(), CliError> {
    let input = Input::resolve(args.input.as_deref())?;
    let policy = if args.skip_invalid {
        InvalidPolicy::Skip
    } else {
        InvalidPolicy::Reject
    };
    let spec_text = args.pipeline.as_deref().unwrap_or(DEFAULT_PIPELINE);
    let pipeline_spec =
        spec::parse(spec_text).map_err(|e| CliError::usage(spec_error(spec_text, &e)))?;
    if let [stage] = pipeline_spec.stages.as_slice() {
        if stage.name == "vio" {
            return crate::vio::run(
                args.input.as_deref(),
                stage,
                args.sensor,
                args.trajectory.as_deref(),
            );
        }
    }
    if args.trajectory.is_some() {
        return Err(CliError::usage(
            "--trajectory is written by the `vio` pipeline (--pipeline vio)",
        ));
    }
    let (sensor, sensor_source) = input.sensor(args.sensor)?;
    let registry = Registry::standard();
    let (chain, detection_log) = detections::build(
        &pipeline_spec,
        &registry,
        sensor,
        args.detections.as_deref(),
        spec_text,
    )?;
    let output = args
        .output
        .as_deref()
        .map(|p| Output::create(p, sensor, false, Default::default()))
        .transpose()?;
    let output_path = args.output.clone().unwrap_or_default();

    let started = Instant::now();
    let reader = input.open(policy)?.packet_size(args.packet.max(1));
    let source = ValidatedSource::new(reader, EventValidator::new(sensor, policy), input.name());
    let counters = source.counters();
    let outcome = if args.realtime.is_some() || args.queue.is_some() || args.batcher.is_some() {
        let config = args.queue.unwrap_or_default();
        threaded::run(
            source,
            chain,
            output,
            &output_path,
            config,
            args.realtime,
            args.batcher,
        )?
    } else {
        inline(source, chain, output, &output_path)?
    };
    let wall_s = started.elapsed().as_secs_f64();

    let counts = counters.snapshot();
    let input_dropped = outcome.queues.first().map_or(0, |q| q.counts.dropped);
    let stats = RunStats {
        input_events: counts.events,
        wall_s,
        events_per_s: rate(counts.events, wall_s),
        stages: outcome
            .links
            .iter()
            .enumerate()
            .map(|(i, r)| StageReport {
                events_per_busy_s: rate(r.stats.items_in, r.busy_ns as f64 * 1e-9),
                name: r.name.clone(),
                items_in: r.stats.items_in,
                items_out: r.stats.items_out,
                filtered: r.stats.filtered,
                dropped: if i == 0 { input_dropped } else { 0 },
                busy_ns: r.busy_ns,
            })
            .collect(),
        input: input.name(),
        sensor: sensor.to_string(),
        pipeline: pipeline_spec.to_string(),
        output_events: outcome.output_events,
        duration_s: counts.span_s(),
        skipped: Skipped {
            malformed_lines: counts.malformed_lines,
            outside_sensor: counts.skipped.outside_sensor,
            time_went_backwards: counts.skipped.time_went_backwards,
        },
        queues: outcome.queues.iter().map(QueueReport::from).collect(),
        latency_us: LatencyReport::from(outcome.latency),
        realtime_speed: args.realtime,
        batcher: outcome.batcher.as_ref().map(BatcherReport::from),
        detections: detection_log.as_ref().map(|l| {
            detections::DetectionsReport::from(&*l.lock().unwrap_or_else(|e| e.into_inner()))
        }),
        error: counts
            .failure
            .clone()
            .or(outcome.failure.clone())
            .or_else(|| {
                detection_log
                    .as_ref()
                    .and_then(|l| l.lock().unwrap_or_else(|e| e.into_inner()).error.clone())
            }),
        evstream_version: env!("CARGO_PKG_VERSION"),
    };
    write_stats(args.stats_json.as_deref(), &stats)?;
    let skipped_total = counts.malformed_lines + counts.skipped.total();
    eprintln!(
        "{}: {} events ({}, sensor {sensor} {}) -> {} -> {} events in {:.3} s ({:.1} M ev/s){}",
        stats.input,
        counts.events,
        if skipped_total > 0 {
            format!(
                "{} malformed lines and {} invalid events skipped",
                counts.malformed_lines,
                counts.skipped.total()
            )
        } else {
            "all valid".to_string()
        },
        sensor_source.describe(),
        stats.pipeline,
        outcome.output_events,
        wall_s,
        stats.events_per_s / 1e6,
        if input_dropped > 0 {
            format!(", {input_dropped} dropped at the input queue")
        } else {
            String::new()
        }
    );
    match stats.error {
        Some(msg) => Err(CliError::data(msg)),
        None => Ok(()),
    }
}

/// What a run produced, however it was hosted.
pub(crate) struct Outcome {
    pub(crate) output_events: u64,
    pub(crate) links: Vec<LinkReport>,
    pub(crate) queues: Vec<QueueStats>,
    pub(crate) latency: LatencySummary,
    pub(crate) batcher: Option<(&'static str, BatcherStats)>,
    pub(crate) failure: Option<String>,
}

/// All stages on the calling thread, no queue: nothing can be dropped.
fn inline(
    source: ValidatedSource,
    mut chain: Chain<Event>,
    mut output: Option<Output>,
    output_path: &Path,
) -> Result<Outcome, CliError> {
    let mut out = Vec::new();
    let mut output_events = 0u64;
    let mut latency = LatencyHistogram::new();
    for packet in source {
        let Ok(packet) = packet else { break };
        let born = Instant::now();
        out.clear();
        chain.process(&packet, &mut out);
        latency.record(born.elapsed(), out.len() as u64);
        output_events += out.len() as u64;
        if let Some(o) = output.as_mut() {
            o.write(&out)
                .map_err(|e| CliError::output(output_path, e))?;
        }
    }
    out.clear();
    chain.flush(&mut out);
    output_events += out.len() as u64;
    if let Some(mut o) = output {
        o.write(&out)
            .map_err(|e| CliError::output(output_path, e))?;
        o.finish().map_err(|e| CliError::output(output_path, e))?;
    }
    Ok(Outcome {
        output_events,
        links: chain.reports(),
        queues: Vec::new(),
        latency: latency.summary(),
        batcher: None,
        failure: None,
    })
}

fn rate(items: u64, seconds: f64) -> f64 {
    if seconds > 0.0 {
        items as f64 / seconds
    } else {
        0.0
    }
}

fn write_stats(target: Option<&str>, stats: &RunStats) -> Result<(), CliError> {
    let Some(target) = target else {
        return Ok(());
    };
    let json = serde_json::to_string_pretty(stats).expect("stats serialise");
    if target == "-" {
        println!("{json}");
        Ok(())
    } else {
        std::fs::write(target, json + "\n").map_err(|e| CliError::output(Path::new(target), e))
    }
}

/// A spec error with the spec and a caret under the position.
pub(crate) fn spec_error(text: &str, e: &spec::SpecError) -> String {
    let col = text[..e.position.min(text.len())].chars().count();
    format!("{}\n  {text}\n  {}^", e.message, " ".repeat(col))
}
