//! `evstream tune`: the IM parameters of paper 002 Table 2 tuned by simulated annealing (§V)
//! against labelled episodes. The last line of standard output is the tuned `intrusion` spec
//! (for `evstream run X --pipeline "$(evstream tune …)" --detections D`); progress goes to
//! standard error.

use std::path::PathBuf;
use std::time::Instant;

use evstream::event::SensorSize;
use evstream::features::intrusion::{IntrusionMonitor, IntrusionParams};
use evstream::features::intrusion_params;
use evstream::spec::{Registry, parse};
use evstream::tune::anneal::{AnnealParams, Epoch, anneal_observed, check};
use evstream::tune::episodes::{ImCost, load_episodes};
use evstream::tune::im_params::{DEFAULT_DISTANCE, ImTunable, table2_space};
use evstream::tune::parallel::effective_threads;

use crate::CliError;
use crate::png;

/// Where the search starts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum Start {
    /// Random within the Table 2 bounds (the paper's, §VI-A).
    Random,
    /// The pipeline's default parameters.
    Defaults,
}

/// Options of `tune`.
#[derive(Debug, clap::Args)]
pub(crate) struct TuneArgs {
    /// Directory of labelled episodes: one sub-folder per episode holding events.txt and
    /// labels.txt (the layout `evstream sim scene --out` writes).
    #[arg(long, value_name = "DIR")]
    episodes: PathBuf,
    /// Annealing epochs (one candidate evaluation over every episode each).
    #[arg(long, default_value_t = 150, value_name = "N")]
    epochs: usize,
    /// Seed of the random start, the perturbations and the acceptance draws.
    #[arg(long, default_value_t = 1, value_name = "S")]
    seed: u64,
    /// Also write the tuned spec (one line) to FILE.
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// Write a PNG of J over the epochs: J(v) of each candidate (grey dots), J(v̂) of the current
    /// solution (blue), the best so far (red); y from 0 (bottom) to 1 (top), grid every 0.1.
    #[arg(long, value_name = "FILE.png")]
    plot: Option<PathBuf>,
    /// Where the search starts.
    #[arg(long, value_enum, default_value_t = Start::Random)]
    start: Start,
    /// Initial temperature Υ_0.
    #[arg(long, default_value_t = 1.0, value_name = "X")]
    upsilon0: f64,
    /// Cooling factor η (Υ_i = Υ_0·η^i).
    #[arg(long, default_value_t = 0.955, value_name = "X")]
    eta: f64,
    /// Perturbation standard deviation σ, in units of each parameter's range.
    #[arg(long, default_value_t = 0.35, value_name = "X")]
    sigma: f64,
    /// Candidates per epoch (the cheapest goes to the acceptance test); 1 is the paper's scheme.
    #[arg(long, default_value_t = 1, value_name = "K")]
    candidates: usize,
    /// Centroid distance of a true positive, pixels (§V-B).
    #[arg(long, default_value_t = DEFAULT_DISTANCE, value_name = "PX")]
    distance: f64,
    /// Threads evaluating (candidate, episode) pairs; 0 = all cores. Results do not depend on it.
    #[arg(long, default_value_t = 0, value_name = "N")]
    threads: usize,
    /// The moving-corners test of the intruder decision, fixed (not tuned) in every candidate:
    /// a feature track counts only if it moved at least PX pixels from where it started
    /// (`intrusion(track_travel=PX)`; 0, the default, is paper 002's decision as published).
    /// A non-zero value is carried into the printed spec.
    #[arg(
        long,
        default_value_t = 0.0,
        value_name = "PX",
        allow_negative_numbers = true
    )]
    track_travel: f64,
    /// Fixed (not tuned) parameters of every candidate, as an `intrusion(…)` spec, e.g.
    /// `intrusion(min_tracks=2, threshold=6)`: each candidate replaces its seven Table 2
    /// parameters (with `--start defaults`, the search starts from the Table 2 values it
    /// names, the defaults for the others). Every parameter of it that differs from the default
    /// is carried into the printed spec. A non-zero --track-travel overrides its `track_travel`.
    /// Default: the defaults.
    #[arg(long, value_name = "SPEC")]
    base: Option<String>,
    /// Sensor size of every episode. Default: per episode, the smallest size holding its events
    /// (what `evstream run` assumes for ECD text).
    #[arg(long, value_name = "WxH")]
    sensor: Option<SensorSize>,
}

fn pct(v: Option<f64>) -> String {
    v.map_or_else(|| "n/a".into(), |v| format!("{:.1}%", 100.0 * v))
}

pub(crate) fn tune(a: TuneArgs) -> Result<(), CliError> {
    if !(a.distance > 0.0 && a.distance.is_finite()) {
        return Err(CliError::usage("--distance must be > 0"));
    }
    if !a.episodes.is_dir() {
        return Err(CliError::usage(format!(
            "{}: not a directory",
            a.episodes.display()
        )));
    }
    let settings = AnnealParams {
        epochs: a.epochs,
        upsilon0: a.upsilon0,
        eta: a.eta,
        sigma: a.sigma,
        candidates: a.candidates,
        restart: 0,
        seed: a.seed,
    };
    let space = table2_space();
    check(&space, &settings, None).map_err(|e| CliError::usage(format!("tune: {e}")))?;
    let mut base = match &a.base {
        Some(text) => base_params(text)?,
        None => IntrusionParams::default(),
    };
    if a.track_travel != 0.0 || a.base.is_none() {
        base.centroid.track_travel = a.track_travel;
    }
    base.centroid
        .validate()
        .map_err(|e| CliError::usage(format!("--track-travel: {e}")))?;
    let episodes =
        load_episodes(&a.episodes, a.sensor).map_err(|e| CliError::data(e.to_string()))?;
    let events: usize = episodes.iter().map(|e| e.events.len()).sum();
    let threads = effective_threads(a.threads);
    eprintln!(
        "tune: {} episode(s), {events} events, {} epoch(s), seed {}, {threads} thread(s)",
        episodes.len(),
        a.epochs,
        a.seed
    );
    let tunable = ImTunable { base };
    let start = match a.start {
        Start::Random => None,
        Start::Defaults => Some(ImTunable::vector(&base)),
    };
    let mut cost = ImCost::new(&episodes, tunable, a.distance, threads);
    let began = Instant::now();
    let epochs = a.epochs;
    let result = anneal_observed(
        &space,
        &settings,
        start.as_deref(),
        &mut cost,
        |i, e: &Epoch| {
            eprintln!(
                "epoch {:>4}/{epochs}  T {:.4}  J(v) {:.4}  J(v^) {:.4}  best {:.4}{}  [{:.1} s]",
                i + 1,
                e.temperature,
                e.candidate,
                e.current,
                e.best,
                if e.accepted { "  accepted" } else { "" },
                began.elapsed().as_secs_f64()
            );
        },
    )
    .map_err(|e| CliError::usage(format!("tune: {e}")))?;
    let spec = tunable.spec(&result.best);
    let confusion = cost.confusions(std::slice::from_ref(&result.best))[0].unwrap_or_default();
    eprintln!(
        "tune: start J {:.4}, best J {:.4} after {} evaluations in {:.1} s",
        result.start_cost,
        result.best_cost,
        result.evaluations,
        began.elapsed().as_secs_f64()
    );
    eprintln!(
        "tune: best on the training episodes: TP {} FP {} TN {} FN {}  Accuracy {}  Precision {}  TPR {}  FPR {}",
        confusion.tp,
        confusion.fp,
        confusion.tn,
        confusion.fn_,
        pct(confusion.accuracy()),
        pct(confusion.precision()),
        pct(confusion.tpr()),
        pct(confusion.fpr())
    );
    if let Some(path) = &a.plot {
        let image = plot(&result.history, result.start_cost);
        std::fs::write(path, image).map_err(|e| CliError::output(path, e))?;
    }
    if let Some(path) = &a.out {
        std::fs::write(path, format!("{spec}\n")).map_err(|e| CliError::output(path, e))?;
    }
    println!("{spec}");
    Ok(())
}

/// The parameters of a `--base` spec: one `intrusion(…)` stage, every parameter valid.
fn base_params(text: &str) -> Result<IntrusionParams, CliError> {
    let bad = |m: String| CliError::usage(format!("--base: {m}"));
    let parsed = parse(text).map_err(|e| bad(e.to_string()))?;
    let [stage] = parsed.stages.as_slice() else {
        return Err(bad(format!(
            "expected one `intrusion(…)` stage, got {}",
            parsed.stages.len()
        )));
    };
    if stage.name != "intrusion" {
        return Err(bad(format!(
            "expected an `intrusion(…)` stage, got `{}`",
            stage.name
        )));
    }
    let p = Registry::standard()
        .read_params(stage, intrusion_params)
        .map_err(|e| bad(e.to_string()))?;
    // The Table 2 values are replaced by every candidate; the rest must be valid as given.
    IntrusionMonitor::new(SensorSize::DAVIS346, p).map_err(|e| bad(e.to_string()))?;
    Ok(p)
}

/// J over the epochs as a PNG (see `--plot`). Epoch 0 is the start.
fn plot(history: &[Epoch], start_cost: f64) -> Vec<u8> {
    const W: usize = 640;
    const H: usize = 360;
    const M: usize = 20;
    let mut rgb = vec![255u8; W * H * 3];
    let mut put = |x: usize, y: usize, c: [u8; 3]| {
        if x < W && y < H {
            rgb[(y * W + x) * 3..(y * W + x) * 3 + 3].copy_from_slice(&c);
        }
    };
    let n = history.len().max(1);
    let px = |i: usize| M + i * (W - 2 * M) / n;
    let py = |j: f64| {
        let j = if j.is_finite() {
            j.clamp(0.0, 1.0)
        } else {
            1.0
        };
        M + ((1.0 - j) * (H - 2 * M) as f64).round() as usize
    };
    for k in 0..=10 {
        let y = py(k as f64 / 10.0);
        let shade = if k == 0 || k == 10 { 120 } else { 225 };
        for x in M..=W - M {
            put(x, y, [shade; 3]);
        }
    }
    for y in M..=H - M {
        put(M, y, [120; 3]);
    }
    let mut series = |values: &mut dyn Iterator<Item = f64>, c: [u8; 3], line: bool| {
        let mut last: Option<(usize, usize)> = None;
        for (i, v) in values.enumerate() {
            let p = (px(i), py(v));
            if let (true, Some(q)) = (line, last) {
                // Steps: horizontal to the new epoch, then vertical.
                for x in q.0..=p.0 {
                    put(x, q.1, c);
                    put(x, q.1 + 1, c);
                }
                let (a, b) = (q.1.min(p.1), q.1.max(p.1));
                for y in a..=b {
                    put(p.0, y, c);
                    put(p.0 + 1, y, c);
                }
            } else {
                for dx in 0..3 {
                    for dy in 0..3 {
                        put(p.0 + dx, p.1 + dy, c);
                    }
                }
            }
            last = Some(p);
        }
    };
    let start = std::iter::once(start_cost);
    series(
        &mut start.clone().chain(history.iter().map(|e| e.candidate)),
        [150, 150, 150],
        false,
    );
    series(
        &mut start.clone().chain(history.iter().map(|e| e.current)),
        [40, 90, 220],
        true,
    );
    series(
        &mut start.chain(history.iter().map(|e| e.best)),
        [220, 40, 40],
        true,
    );
    png::encode(W as u32, H as u32, &rgb)
}
