//! Paper 000's claim, measured: how many events can saliency sampling discard while the features
//! of the scene are still found?
//!
//!     cargo run --release --example saliency_coverage                  # the bundled ECD slices
//!     cargo run --release --example saliency_coverage -- FILE.txt WxH   # any ECD text recording
//!
//! Paper 000 (§3.5) reports a threshold τ that "discards ≈ 70 % of events while maintaining 98 %
//! of feature coverage". Features here are Harris corners on accumulated event images (see
//! `harris.rs`; the corner and tracking stages will replace them when they exist): each
//! recording is cut into consecutive windows of `pixels / 8` events; the corners of each
//! window's full image are the reference; a sampler sees the same windows in sequence (one
//! stateful stage, so its state carries over as in a live run) and the corners of the image of
//! the events it kept are compared with the reference:
//!
//! - **detectable**: share of reference corners where the sampled image's Harris response still
//!   reaches the detector's threshold within 3 px;
//! - **strict**: share of reference corners with a detected corner (after non-maximum and
//!   minimum-distance pruning) within 3 px — this also counts the detector's own instability
//!   when the image is resampled, so even a lossless resampling scores below 100 %.
//!
//! Samplers, each at the same kept fractions: `saliency` (the stage, adaptive τ), `random`
//! (each event kept with probability q — the baseline any sampler must beat), `same-pixel`
//! (the same adaptive rule on the time since the pixel's own last event only — what the
//! spatial factor of S adds), and `apm` at a few ω (its kept fraction is what it is).

mod harris;

use std::error::Error;

use evstream::event::{Event, SensorSize};
use evstream::filter::apm::{Apm, ApmParams};
use evstream::filter::saliency::{Saliency, SaliencyParams};
use evstream::io::ecd::EcdReader;
use evstream::rng::SeededRng;
use evstream::stage::{BoxedStage, Stage, filter_fn};

use harris::Image;

const KEEPS: [f64; 4] = [0.5, 0.3, 0.2, 0.1];
const OMEGAS: [f64; 3] = [0.1, 0.3, 0.5];

struct Recording {
    name: String,
    sensor: SensorSize,
    events: Vec<Event>,
}

fn read(path: &str, sensor: SensorSize, name: String) -> Result<Recording, Box<dyn Error>> {
    let mut events = Vec::new();
    for packet in EcdReader::open(path)? {
        events.extend(packet?);
    }
    Ok(Recording {
        name,
        sensor,
        events,
    })
}

fn image(sensor: SensorSize, events: &[Event]) -> Image {
    let mut img = Image::zeros(usize::from(sensor.width()), usize::from(sensor.height()));
    for e in events {
        img.data[sensor.index(e.x, e.y)] += 1.0;
    }
    img
}

/// The same-pixel baseline: `S = Δt` at the event's own pixel, the adaptive rule of `saliency`.
fn same_pixel(sensor: SensorSize, keep: f64) -> BoxedStage<Event> {
    let p = SaliencyParams::adaptive(keep);
    let (up, down) = ((p.rate * (1.0 - keep)).exp(), (-p.rate * keep).exp());
    let mut last = vec![i64::MIN; sensor.pixel_count()];
    let mut tau = p.tau * p.sigma_t.as_micros() as f64;
    Box::new(filter_fn("same-pixel", move |e: &Event| {
        let i = sensor.index(e.x, e.y);
        let s = if last[i] == i64::MIN {
            f64::INFINITY
        } else {
            e.t.0.saturating_sub(last[i]) as f64
        };
        last[i] = e.t.0;
        let kept = s > tau;
        tau = (tau * if kept { up } else { down }).clamp(1e-12, 1e15);
        kept
    }))
}

fn random(keep: f64, seed: u64) -> BoxedStage<Event> {
    let mut rng = SeededRng::new(seed);
    Box::new(filter_fn("random", move |_: &Event| rng.chance(keep)))
}

struct Row {
    sampler: String,
    kept: usize,
    total: usize,
    reference: usize,
    found: usize,
    matched: usize,
}

fn measure(rec: &Recording, sampler: String, mut stage: BoxedStage<Event>) -> Row {
    let window = rec.sensor.pixel_count() / 8;
    let mut row = Row {
        sampler,
        kept: 0,
        total: 0,
        reference: 0,
        found: 0,
        matched: 0,
    };
    let mut kept = Vec::new();
    for chunk in rec.events.chunks_exact(window) {
        let reference = harris::corners(&harris::response(&image(rec.sensor, chunk)));
        kept.clear();
        stage.process(chunk, &mut kept);
        let r = harris::response(&image(rec.sensor, &kept));
        row.kept += kept.len();
        row.total += chunk.len();
        row.reference += reference.len();
        row.found += harris::found(&reference, &r);
        row.matched += harris::matched(&reference, &harris::corners(&r));
    }
    row
}

fn pct(a: usize, b: usize) -> f64 {
    if b == 0 {
        0.0
    } else {
        100.0 * a as f64 / b as f64
    }
}

fn main() -> Result<(), Box<dyn Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut recordings = Vec::new();
    if args.is_empty() {
        for name in [
            "shapes_rotation",
            "boxes_rotation",
            "dynamic_rotation",
            "poster_rotation",
        ] {
            let path = format!("{}/data/ecd/{name}/events.txt", env!("CARGO_MANIFEST_DIR"));
            recordings.push(read(&path, SensorSize::DAVIS240, format!("ecd/{name}"))?);
        }
    } else {
        if args.len() % 2 != 0 {
            return Err("arguments come in pairs: FILE.txt WxH".into());
        }
        for pair in args.chunks(2) {
            let sensor: SensorSize = pair[1].parse()?;
            let name = std::path::Path::new(&pair[0])
                .file_name()
                .map_or(pair[0].clone(), |n| n.to_string_lossy().into_owned());
            recordings.push(read(&pair[0], sensor, name)?);
        }
    }

    // A recording shorter than one window has no reference corners: it is left out (and out of
    // the means) with a note rather than counted as 0 %.
    recordings.retain(|rec| {
        let enough = rec.events.len() >= rec.sensor.pixel_count() / 8;
        if !enough {
            eprintln!(
                "{}: {} events, fewer than one window ({}): skipped",
                rec.name,
                rec.events.len(),
                rec.sensor.pixel_count() / 8
            );
        }
        enough
    });
    if recordings.is_empty() {
        return Err("no recording holds a whole window of events".into());
    }
    let mut all: Vec<(String, Row)> = Vec::new();
    for rec in &recordings {
        let s = rec.sensor;
        let mut samplers: Vec<(String, BoxedStage<Event>)> = Vec::new();
        for q in KEEPS {
            samplers.push((
                format!("saliency keep={q}"),
                Box::new(Saliency::new(s, SaliencyParams::adaptive(q))?),
            ));
            samplers.push((format!("random p={q}"), random(q, 7)));
            samplers.push((format!("same-pixel keep={q}"), same_pixel(s, q)));
        }
        for omega in OMEGAS {
            let p = ApmParams {
                omega,
                ..ApmParams::default()
            };
            samplers.push((format!("apm omega={omega}"), Box::new(Apm::new(s, p)?)));
        }
        for (name, stage) in samplers {
            all.push((rec.name.clone(), measure(rec, name, stage)));
        }
    }

    println!(
        "| recording | sampler | events kept | discarded | reference corners | detectable | strict |"
    );
    println!("|---|---|---:|---:|---:|---:|---:|");
    for (rec, r) in &all {
        println!(
            "| {rec} | {} | {} / {} | {:.1} % | {} | {:.1} % | {:.1} % |",
            r.sampler,
            r.kept,
            r.total,
            100.0 - pct(r.kept, r.total),
            r.reference,
            pct(r.found, r.reference),
            pct(r.matched, r.reference),
        );
    }
    // Averages over the recordings (each recording weighs the same).
    println!("\nMean over {} recordings:\n", recordings.len());
    println!("| sampler | discarded | detectable | strict |");
    println!("|---|---:|---:|---:|");
    let samplers: Vec<String> = all
        .iter()
        .take(all.len() / recordings.len())
        .map(|(_, r)| r.sampler.clone())
        .collect();
    for name in samplers {
        let rows: Vec<&Row> = all
            .iter()
            .filter(|(_, r)| r.sampler == name)
            .map(|(_, r)| r)
            .collect();
        let mean =
            |f: &dyn Fn(&Row) -> f64| rows.iter().map(|r| f(r)).sum::<f64>() / rows.len() as f64;
        println!(
            "| {name} | {:.1} % | {:.1} % | {:.1} % |",
            mean(&|r| 100.0 - pct(r.kept, r.total)),
            mean(&|r| pct(r.found, r.reference)),
            mean(&|r| pct(r.matched, r.reference)),
        );
    }
    Ok(())
}
