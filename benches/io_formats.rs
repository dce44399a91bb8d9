//! Decoding throughput per format, from memory, in 256 KiB chunks as a file reader feeds them
//! (`Throughput::Elements` = events decoded).
//!
//! Inputs: the bundled AEDAT4 recording (`data/aedat4/davis346_emlb_demo01.aedat4`, LZ4, as
//! dv-processing wrote it); the Prophesee recordings in `../shared/data/prophesee/` when present
//! (skipped with a message otherwise — they are LGPL and not in the repository); and, always, the
//! synthetic DAVIS346 stream (`common::synthetic_346`, moving edges + noise, ~5 M events)
//! written by evstream's own writers in every format. `scripts/bench_formats.py` runs this bench
//! and times faery and expelliarmus on the same files.

mod common;

use std::io::Cursor;
use std::path::PathBuf;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use evstream::event::{Event, InvalidPolicy, SensorSize};
use evstream::io::aedat4::{Aedat4Decoder, Aedat4Options, Aedat4Writer, Compression};
use evstream::io::csv::{CsvParser, CsvWriter};
use evstream::io::prophesee::{DatDecoder, Evt2Decoder, Evt2Writer, Evt3Decoder, Evt3Writer};
use evstream::io::text::LineDecoder;
use evstream::io::{Decoder, Packet};

const CHUNK: usize = 256 * 1024;

fn decode<D: Decoder>(mut d: D, bytes: &[u8], out: &mut Packet) -> usize {
    let mut n = 0;
    for chunk in bytes.chunks(CHUNK) {
        d.feed(chunk, out).unwrap();
        n += out.events.len();
        out.clear();
    }
    d.finish(out).unwrap();
    n + out.events.len()
}

fn decode_csv(bytes: &[u8], out: &mut Vec<Event>) -> usize {
    let mut d = LineDecoder::new(CsvParser::default(), InvalidPolicy::Reject);
    let mut n = 0;
    for chunk in bytes.chunks(CHUNK) {
        d.feed(chunk, out).unwrap();
        n += out.len();
        out.clear();
    }
    d.finish(out).unwrap();
    n + out.len()
}

fn shared(name: &str) -> Option<Vec<u8>> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let candidates = [
        root.join("../shared/data/prophesee").join(name),
        root.join("../../shared/data/prophesee").join(name),
    ];
    match candidates.iter().find(|p| p.is_file()) {
        Some(p) => Some(std::fs::read(p).unwrap()),
        None => {
            eprintln!("io_formats: ../shared/data/prophesee/{name} absent, its bench is skipped");
            None
        }
    }
}

fn aedat4(events: &[Event], sensor: SensorSize, compression: Compression) -> Vec<u8> {
    let options = Aedat4Options {
        compression,
        ..Aedat4Options::default()
    };
    let mut w = Aedat4Writer::new(Cursor::new(Vec::new()), sensor, options).unwrap();
    w.write_events(events).unwrap();
    w.finish().unwrap().into_inner()
}

fn dat(events: &[Event], sensor: SensorSize) -> Vec<u8> {
    let mut b = format!(
        "% Version 2\n% Width {}\n% Height {}\n",
        sensor.width(),
        sensor.height()
    )
    .into_bytes();
    b.extend([0x0c, 8]);
    for e in events {
        let a = u32::from(e.x) | (u32::from(e.y) << 14) | (u32::from(e.polarity) << 28);
        b.extend((e.t.0 as u32).to_le_bytes());
        b.extend(a.to_le_bytes());
    }
    b
}

/// A named input and the function decoding it (returns the events).
type Input = (&'static str, Vec<u8>, fn(&[u8], &mut Packet) -> usize);

fn bench(c: &mut Criterion) {
    let (sensor, events) = common::synthetic_346();
    let mut out = Packet::new();
    let mut group = c.benchmark_group("io_decode");
    group.sample_size(10);

    let real = std::fs::read(format!(
        "{}/data/aedat4/davis346_emlb_demo01.aedat4",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap();
    let inputs: Vec<Input> = vec![
        ("aedat4_lz4_real", real, |b, o| {
            decode(Aedat4Decoder::new(), b, o)
        }),
        (
            "aedat4_lz4_synthetic",
            aedat4(&events, sensor, Compression::Lz4),
            |b, o| decode(Aedat4Decoder::new(), b, o),
        ),
        (
            "aedat4_zstd_synthetic",
            aedat4(&events, sensor, Compression::Zstd),
            |b, o| decode(Aedat4Decoder::new(), b, o),
        ),
        (
            "aedat4_none_synthetic",
            aedat4(&events, sensor, Compression::None),
            |b, o| decode(Aedat4Decoder::new(), b, o),
        ),
        (
            "evt2_synthetic",
            {
                let mut w = Evt2Writer::new(Vec::new(), sensor).unwrap();
                w.write_events(&events).unwrap();
                w.finish().unwrap()
            },
            |b, o| decode(Evt2Decoder::new(), b, o),
        ),
        (
            "evt3_synthetic",
            {
                let mut w = Evt3Writer::new(Vec::new(), sensor).unwrap();
                w.write_events(&events).unwrap();
                w.finish().unwrap()
            },
            |b, o| decode(Evt3Decoder::new(), b, o),
        ),
        ("dat_synthetic", dat(&events, sensor), |b, o| {
            decode(DatDecoder::new(), b, o)
        }),
    ];
    let mut inputs = inputs;
    if let Some(b) = shared("evt2_640x480.raw") {
        inputs.push(("evt2_real", b, |b, o| decode(Evt2Decoder::new(), b, o)));
    }
    if let Some(b) = shared("evt3_1280x720.raw") {
        inputs.push(("evt3_real", b, |b, o| decode(Evt3Decoder::new(), b, o)));
    }
    // A DAT file named by the environment (scripts/bench_formats.py writes one with faery).
    if let Ok(path) = std::env::var("EVSTREAM_BENCH_DAT") {
        inputs.push(("dat_file", std::fs::read(path).unwrap(), |b, o| {
            decode(DatDecoder::new(), b, o)
        }));
    }
    for (name, bytes, f) in &inputs {
        let n = f(bytes, &mut out);
        group.throughput(Throughput::Elements(n as u64));
        group.bench_function(*name, |b| b.iter(|| f(bytes, &mut out)));
    }

    let mut w = CsvWriter::new(Vec::new()).unwrap();
    w.write_events(&events).unwrap();
    let csv = w.finish().unwrap();
    let mut evs = Vec::new();
    let n = decode_csv(&csv, &mut evs);
    group.throughput(Throughput::Elements(n as u64));
    group.bench_function("csv_synthetic", |b| b.iter(|| decode_csv(&csv, &mut evs)));
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
