//! Judging the denoisers on labelled noise: real recordings with background-activity noise
//! injected at 1, 5 and 10 Hz per pixel, every event labelled signal or noise, and every filter
//! scored by SR, NR and SNR at its defaults and by the area under its ROC curve over a sweep of
//! its time parameter.
//!
//!     cargo run --release --example denoise_eval
//!
//! Recordings:
//! - the four bundled ECD slices (DAVIS240C, `data/ecd/`), always;
//! - the AEDAT4 recordings of `../shared/data/aedat4/` (DAVIS346, DVXplorer), converted to ECD
//!   text by `python3 scripts/shared_to_ecd.py` into `target/shared_ecd/` — skipped with a
//!   message when `../shared/data` is absent or not converted;
//! - one synthetic stream (moving edges on a DAVIS346, 0.5 s, 800 px/s), whose signal is
//!   noise-free.
//!
//! Filters, at their documented defaults: `baf` (2 ms), `stcf` (25 ms, k = 2, polarity),
//! `knoise` (1 ms), `refractory` (100 µs), `femf8n` with k = 1, 5, 10 (Δt = 10 ms,
//! T_dist = 8k − 1). The ROC sweeps each filter's time parameter (BAF/STCF/KNoise window,
//! refractory period, FEMF-8N Δt) over 50 µs … 200 ms; AUC by `metrics::denoise::auc`.
//!
//! Last, paper 004's claim is put to the test: does FEMF-8N with k = 5 keep more signal than
//! BAF at a lower noise ratio? Both at their defaults, and against BAF's ROC at FEMF-8N's NR.
//!
//! A real recording carries the sensor's own noise, labelled signal here: scores measure how a
//! filter treats the *injected* noise versus everything the camera delivered.

use std::error::Error;
use std::path::{Path, PathBuf};

use evstream::event::{Event, SensorSize, TimeDelta};
use evstream::filter::baf::{BackgroundActivity, BafParams};
use evstream::filter::femf8n::{Femf8n, Femf8nParams};
use evstream::filter::knoise::{KNoise, KNoiseParams};
use evstream::filter::refractory::{Refractory, RefractoryParams};
use evstream::filter::stcf::{Stcf, StcfParams};
use evstream::io::ecd::EcdReader;
use evstream::metrics::denoise::{DenoiseCounts, RocPoint, auc, score};
use evstream::sim::{MovingEdges, noise};
use evstream::stage::{BoxedStage, Stage};

const RATES_HZ: [f64; 3] = [1.0, 5.0, 10.0];
const SWEEP_US: [i64; 12] = [
    50, 100, 200, 500, 1_000, 2_000, 5_000, 10_000, 20_000, 50_000, 100_000, 200_000,
];
const SEED: u64 = 20_260_104;

struct Recording {
    name: String,
    sensor: SensorSize,
    events: Vec<Event>,
    real: bool,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Filter {
    Baf,
    Stcf,
    KNoise,
    Refractory,
    Femf(u8),
}

const FILTERS: [Filter; 7] = [
    Filter::Baf,
    Filter::Stcf,
    Filter::KNoise,
    Filter::Refractory,
    Filter::Femf(1),
    Filter::Femf(5),
    Filter::Femf(10),
];

impl Filter {
    fn label(self) -> String {
        match self {
            Filter::Baf => "BAF".into(),
            Filter::Stcf => "STCF".into(),
            Filter::KNoise => "KNoise".into(),
            Filter::Refractory => "refractory".into(),
            Filter::Femf(k) => format!("FEMF-8N k={k}"),
        }
    }

    /// The filter at its defaults, or with its time parameter set to `us`.
    fn build(self, sensor: SensorSize, us: Option<i64>) -> BoxedStage<Event> {
        let t = |default: TimeDelta| us.map_or(default, TimeDelta::from_micros);
        match self {
            Filter::Baf => {
                let window = t(BafParams::default().window);
                Box::new(BackgroundActivity::new(sensor, BafParams { window }).unwrap())
            }
            Filter::Stcf => {
                let d = StcfParams::default();
                let p = StcfParams {
                    window: t(d.window),
                    ..d
                };
                Box::new(Stcf::new(sensor, p).unwrap())
            }
            Filter::KNoise => {
                let window = t(KNoiseParams::default().window);
                Box::new(KNoise::new(sensor, KNoiseParams { window }).unwrap())
            }
            Filter::Refractory => {
                let period = t(RefractoryParams::default().period);
                Box::new(Refractory::new(sensor, RefractoryParams { period }).unwrap())
            }
            Filter::Femf(k) => {
                let d = Femf8nParams::with_k(k);
                let p = Femf8nParams {
                    window: t(d.window),
                    ..d
                };
                Box::new(Femf8n::new(sensor, p).unwrap())
            }
        }
    }
}

/// One filter on one noisy stream: counts at the defaults and the ROC.
struct Result1 {
    at_default: DenoiseCounts,
    roc: Vec<RocPoint>,
}

fn run(mut stage: BoxedStage<Event>, events: &[Event], out: &mut Vec<Event>) {
    out.clear();
    for packet in events.chunks(4096) {
        stage.process(packet, out);
    }
    stage.flush(out);
}

fn evaluate(filter: Filter, sensor: SensorSize, labelled: &[noise::Labelled]) -> Result1 {
    let events: Vec<Event> = labelled.iter().map(|l| l.event).collect();
    let mut out = Vec::with_capacity(events.len());
    let mut counts = |us: Option<i64>| {
        run(filter.build(sensor, us), &events, &mut out);
        score(labelled.iter().map(|l| (l.event, l.noise)), &out)
            .expect("filters keep a subsequence")
    };
    let at_default = counts(None);
    let roc = SWEEP_US
        .iter()
        .map(|&us| counts(Some(us)).roc_point(us as f64))
        .collect();
    Result1 { at_default, roc }
}

/// SR of a ROC curve at noise ratio `nr`, by linear interpolation (closed by (0,0) and (1,1)).
fn sr_at(roc: &[RocPoint], nr: f64) -> f64 {
    let mut pts: Vec<(f64, f64)> = roc
        .iter()
        .map(|p| (p.noise_ratio, p.signal_ratio))
        .collect();
    pts.push((0.0, 0.0));
    pts.push((1.0, 1.0));
    pts.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    for w in pts.windows(2) {
        if w[0].0 <= nr && nr <= w[1].0 {
            if w[1].0 == w[0].0 {
                return w[1].1;
            }
            return w[0].1 + (w[1].1 - w[0].1) * (nr - w[0].0) / (w[1].0 - w[0].0);
        }
    }
    f64::NAN
}

fn read_ecd(path: &Path) -> Result<Vec<Event>, Box<dyn Error>> {
    let mut events = Vec::new();
    for packet in EcdReader::open(path)? {
        events.extend(packet?);
    }
    Ok(events)
}

fn shared_data() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("EVSTREAM_SHARED_DATA") {
        return Some(PathBuf::from(p));
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    [root.parent(), root.parent().and_then(Path::parent)]
        .into_iter()
        .flatten()
        .map(|b| b.join("shared").join("data"))
        .find(|p| p.is_dir())
}

fn recordings() -> Result<Vec<Recording>, Box<dyn Error>> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut out = Vec::new();
    for name in [
        "boxes_rotation",
        "dynamic_rotation",
        "poster_rotation",
        "shapes_rotation",
    ] {
        out.push(Recording {
            name: format!("ecd/{name}"),
            sensor: SensorSize::DAVIS240,
            events: read_ecd(&root.join("data/ecd").join(name).join("events.txt"))?,
            real: true,
        });
    }
    match shared_data() {
        None => eprintln!("skipping the AEDAT4 recordings: ../shared/data is absent"),
        Some(shared) => {
            let converted = root.join("target/shared_ecd");
            let mut stems: Vec<String> = std::fs::read_dir(shared.join("aedat4"))?
                .filter_map(|e| e.ok())
                .filter_map(|e| {
                    let p = e.path();
                    (p.extension()? == "aedat4")
                        .then(|| p.file_stem()?.to_str().map(String::from))?
                })
                .collect();
            stems.sort();
            for stem in stems {
                let dir = converted.join(&stem);
                let (events, sensor) = (dir.join("events.txt"), dir.join("sensor.txt"));
                if !events.is_file() || !sensor.is_file() {
                    eprintln!(
                        "skipping aedat4/{stem}: not converted (run python3 scripts/shared_to_ecd.py)"
                    );
                    continue;
                }
                let sensor: SensorSize = std::fs::read_to_string(sensor)?.trim().parse()?;
                out.push(Recording {
                    name: format!("aedat4/{stem}"),
                    sensor,
                    events: read_ecd(&events)?,
                    real: true,
                });
            }
        }
    }
    let sensor = SensorSize::DAVIS346;
    out.push(Recording {
        name: "synthetic edges 346x260".into(),
        sensor,
        events: MovingEdges::new(sensor, TimeDelta::from_millis(500), SEED).generate(),
        real: false,
    });
    Ok(out)
}

fn f3(x: f64) -> String {
    format!("{x:.3}")
}

fn db(x: f64) -> String {
    if x.is_finite() {
        format!("{x:.1}")
    } else if x > 0.0 {
        "+inf".into()
    } else {
        "-inf".into()
    }
}

fn main() -> Result<(), Box<dyn Error>> {
    let recs = recordings()?;
    println!("## Recordings\n");
    println!("| recording | sensor | events | span (ms) |");
    println!("|---|---|---:|---:|");
    for r in &recs {
        let span = (r.events.last().unwrap().t - r.events[0].t).as_micros() as f64 / 1000.0;
        println!(
            "| {} | {} | {} | {span:.1} |",
            r.name,
            r.sensor,
            r.events.len()
        );
    }

    // results[recording][rate][filter]
    let mut results: Vec<Vec<Vec<Result1>>> = Vec::new();
    let mut input_snr: Vec<Vec<f64>> = Vec::new();
    for (ri, r) in recs.iter().enumerate() {
        let start = r.events[0].t;
        let duration = r.events.last().unwrap().t - start + TimeDelta(1);
        let mut per_rate = Vec::new();
        let mut snrs = Vec::new();
        for (qi, &hz) in RATES_HZ.iter().enumerate() {
            let seed = SEED + 100 * ri as u64 + qi as u64;
            let labelled =
                noise::add_background_activity(&r.events, r.sensor, hz, start, duration, seed);
            let per_filter: Vec<Result1> = FILTERS
                .iter()
                .map(|&f| evaluate(f, r.sensor, &labelled))
                .collect();
            snrs.push(per_filter[0].at_default.input_snr_db());
            per_rate.push(per_filter);
        }
        eprintln!("evaluated {}", r.name);
        results.push(per_rate);
        input_snr.push(snrs);
    }

    println!("\n## SR / NR / SNR (dB) at the defaults, and AUC over the sweep\n");
    print!("| recording | filter |");
    for hz in RATES_HZ {
        print!(" SR @{hz} | NR @{hz} | SNR @{hz} | AUC @{hz} |");
    }
    println!();
    println!("|---|---|{}", "---:|".repeat(4 * RATES_HZ.len()));
    for (ri, r) in recs.iter().enumerate() {
        print!("| {} | *input* |", r.name);
        for s in &input_snr[ri] {
            print!(" 1 | 1 | {} | |", db(*s));
        }
        println!();
        for (fi, f) in FILTERS.iter().enumerate() {
            print!("| {} | {} |", r.name, f.label());
            for per_rate in &results[ri] {
                let res = &per_rate[fi];
                let c = res.at_default;
                print!(
                    " {} | {} | {} | {} |",
                    f3(c.signal_ratio()),
                    f3(c.noise_ratio()),
                    db(c.snr_db()),
                    f3(auc(&res.roc))
                );
            }
            println!();
        }
    }

    let real: Vec<usize> = (0..recs.len()).filter(|&i| recs[i].real).collect();
    println!(
        "\n## Means over the {} real recordings (SR / NR / SNR at the defaults, AUC)\n",
        real.len()
    );
    print!("| filter |");
    for hz in RATES_HZ {
        print!(" {hz} Hz/px: SR | NR | SNR | AUC |");
    }
    println!();
    println!("|---|{}", "---:|".repeat(4 * RATES_HZ.len()));
    for (fi, f) in FILTERS.iter().enumerate() {
        print!("| {} |", f.label());
        for (qi, _) in RATES_HZ.iter().enumerate() {
            let mean = |g: &dyn Fn(&Result1) -> f64| {
                real.iter().map(|&ri| g(&results[ri][qi][fi])).sum::<f64>() / real.len() as f64
            };
            print!(
                " {} | {} | {} | {} |",
                f3(mean(&|r| r.at_default.signal_ratio())),
                f3(mean(&|r| r.at_default.noise_ratio())),
                db(mean(&|r| r.at_default.snr_db())),
                f3(mean(&|r| auc(&r.roc)))
            );
        }
        println!();
    }

    let baf = FILTERS.iter().position(|&f| f == Filter::Baf).unwrap();
    let femf = FILTERS.iter().position(|&f| f == Filter::Femf(5)).unwrap();
    println!("\n## Paper 004's claim: FEMF-8N (k = 5) keeps more signal than BAF at a lower NR\n");
    println!(
        "| recording | Hz/px | BAF SR | BAF NR | FEMF-8N SR | FEMF-8N NR | both better? | BAF SR at FEMF-8N's NR | FEMF-8N AUC | BAF AUC |"
    );
    println!("|---|---:|---:|---:|---:|---:|---|---:|---:|---:|");
    let (mut both, mut roc_wins, mut total) = (0, 0, 0);
    for (ri, r) in recs.iter().enumerate() {
        for (qi, hz) in RATES_HZ.iter().enumerate() {
            let (b, f) = (&results[ri][qi][baf], &results[ri][qi][femf]);
            let (bc, fc) = (b.at_default, f.at_default);
            let better =
                fc.signal_ratio() > bc.signal_ratio() && fc.noise_ratio() < bc.noise_ratio();
            let baf_sr = sr_at(&b.roc, fc.noise_ratio());
            both += usize::from(better);
            roc_wins += usize::from(fc.signal_ratio() > baf_sr);
            total += 1;
            println!(
                "| {} | {hz} | {} | {} | {} | {} | {} | {} | {} | {} |",
                r.name,
                f3(bc.signal_ratio()),
                f3(bc.noise_ratio()),
                f3(fc.signal_ratio()),
                f3(fc.noise_ratio()),
                if better { "yes" } else { "no" },
                f3(baf_sr),
                f3(auc(&f.roc)),
                f3(auc(&b.roc)),
            );
        }
    }
    println!(
        "\nFEMF-8N (k = 5) beats BAF on both SR and NR at the defaults in {both} of {total} cases; \
         it keeps more signal than BAF's ROC at the same NR in {roc_wins} of {total}."
    );
    Ok(())
}
