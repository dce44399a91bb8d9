//! Every format through `io::open`: detection, the bundled AEDAT4 recordings, write-then-read
//! round trips of every writer on real and synthetic streams, packets, and faults.

mod common;

use std::io::{Cursor, Read};
use std::path::PathBuf;

use evstream::event::{Event, InvalidPolicy, SensorSize, Timestamp};
use evstream::io::aedat4::{Aedat4Options, Aedat4Writer, Compression};
use evstream::io::csv::CsvWriter;
use evstream::io::ecd::EcdWriter;
use evstream::io::prophesee::{Evt2Writer, Evt3Writer};
use evstream::io::{self, DecodeErrorKind, Format, Packet, ReadError, Recording};

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("evstream-io-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn bundled(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("data/aedat4")
        .join(name)
}

fn read_all(r: Recording) -> Packet {
    let mut all = Packet::new();
    for p in r {
        all.append(&mut p.unwrap());
    }
    all
}

#[test]
fn the_bundled_aedat4_recordings_open_with_their_sensor_and_streams() {
    let r = io::open(bundled("davis346_emlb_demo01.aedat4")).unwrap();
    assert_eq!(r.format(), Format::Aedat4);
    assert_eq!(r.sensor(), Some(SensorSize::DAVIS346));
    let all = read_all(r.packet_size(1000));
    // As dv-processing and faery read it (scripts/check_formats.py).
    assert_eq!(all.events.len(), 319_512);
    assert_eq!(
        (all.imu.len(), all.triggers.len(), all.frames.len()),
        (510, 52, 13)
    );
    assert!(all.events.windows(2).all(|w| w[0].t <= w[1].t));
    assert!(
        all.events
            .iter()
            .all(|e| SensorSize::DAVIS346.contains(e.x, e.y))
    );
    // This file's accelerometer reads zero, its gyroscope does not.
    assert!(all.imu.iter().all(|s| s.accel.norm() == 0.0));
    assert!(all.imu.iter().any(|s| s.gyro.norm() > 0.0));
    let f = all.frames[0];
    assert_eq!((f.width, f.height, f.pixel_bytes), (346, 260, 346 * 260));
}

#[test]
fn packets_hold_at_most_the_requested_number_of_items() {
    let r = io::open(bundled("davis346_short.aedat4"))
        .unwrap()
        .packet_size(500);
    let mut total = 0;
    for p in r {
        let p = p.unwrap();
        assert!(p.events.len() <= 500 && p.imu.len() <= 500);
        total += p.events.len();
    }
    assert_eq!(total, 6676);
}

/// Writes `events` with every writer into files named by their extension, and reads each back
/// through `io::open`.
fn round_trip(events: &[Event], sensor: SensorSize, stem: &str) {
    let files: Vec<(PathBuf, Format)> = vec![
        (tmp(&format!("{stem}.aedat4")), Format::Aedat4),
        (tmp(&format!("{stem}_zstd.aedat4")), Format::Aedat4),
        (tmp(&format!("{stem}.raw")), Format::Evt2),
        (tmp(&format!("{stem}_evt3.raw")), Format::Evt3),
        (tmp(&format!("{stem}.csv")), Format::Csv),
        (tmp(&format!("{stem}.txt")), Format::EcdText),
    ];
    for (i, (path, format)) in files.iter().enumerate() {
        let file = std::fs::File::create(path).unwrap();
        match i {
            0 | 1 => {
                let options = Aedat4Options {
                    compression: if i == 0 {
                        Compression::Lz4
                    } else {
                        Compression::Zstd
                    },
                    ..Aedat4Options::default()
                };
                let mut w = Aedat4Writer::new(file, sensor, options).unwrap();
                w.write_events(events).unwrap();
                w.finish().unwrap();
            }
            2 => {
                let mut w = Evt2Writer::new(file, sensor).unwrap();
                w.write_events(events).unwrap();
                w.finish().unwrap();
            }
            3 => {
                let mut w = Evt3Writer::new(file, sensor).unwrap();
                w.write_events(events).unwrap();
                w.finish().unwrap();
            }
            4 => {
                let mut w = CsvWriter::new(file).unwrap();
                w.write_events(events).unwrap();
                w.finish().unwrap();
            }
            _ => {
                let mut w = EcdWriter::new(file);
                w.write_events(events).unwrap();
                w.finish().unwrap();
            }
        }
        let r = io::open(path).unwrap();
        assert_eq!(r.format(), *format, "{}", path.display());
        if format.has_sensor_size() {
            assert_eq!(r.sensor(), Some(sensor), "{}", path.display());
        }
        let back = read_all(r).events;
        assert_eq!(back.len(), events.len(), "{}", path.display());
        assert!(back == events, "{}: events differ", path.display());
    }
}

#[test]
fn every_writer_round_trips_a_real_recording() {
    let events = common::slice("shapes_rotation");
    round_trip(&events, SensorSize::DAVIS240, "shapes");
}

#[test]
fn every_writer_round_trips_synthetic_streams_on_unusual_sensors() {
    for (w, h, seed) in [(31, 7, 1), (640, 480, 2), (1280, 720, 3)] {
        let (sensor, events) = common::edges(w, h, 50, seed);
        assert!(!events.is_empty());
        round_trip(&events, sensor, &format!("edges_{w}x{h}"));
    }
}

#[test]
fn a_truncated_file_delivers_its_good_packets_then_a_typed_error() {
    let events = common::slice("boxes_rotation");
    let path = tmp("truncated.aedat4");
    let mut w = Aedat4Writer::new(
        std::fs::File::create(&path).unwrap(),
        SensorSize::DAVIS240,
        Aedat4Options::default(),
    )
    .unwrap();
    w.write_events(&events).unwrap();
    w.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let mut got = Vec::new();
    let mut err = None;
    for p in io::open(&path).unwrap() {
        match p {
            Ok(p) => got.extend(p.events),
            Err(e) => err = Some(e),
        }
    }
    assert!(!got.is_empty() && got.len() < events.len());
    assert_eq!(got[..], events[..got.len()]);
    match err {
        Some(ReadError::Decode(e)) => assert_eq!(e.kind, DecodeErrorKind::Truncated),
        other => panic!("expected a truncation, got {other:?}"),
    }
}

#[test]
fn io_errors_name_the_offset_and_unknown_content_is_refused() {
    struct Failing(Cursor<Vec<u8>>, usize);
    impl Read for Failing {
        fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
            if self.1 == 0 {
                return Err(std::io::Error::other("cable pulled"));
            }
            self.1 -= 1;
            let n = buf.len().min(1000);
            self.0.read(&mut buf[..n])
        }
    }
    let bytes = std::fs::read(bundled("davis346_short.aedat4")).unwrap();
    let source = Box::new(Failing(Cursor::new(bytes), 50));
    let r = Recording::from_reader(source, Format::Aedat4, InvalidPolicy::Reject).unwrap();
    let mut last = None;
    for p in r {
        if let Err(e) = p {
            last = Some(e);
        }
    }
    match last {
        Some(ReadError::Io { offset, .. }) => assert_eq!(offset, 50_000),
        other => panic!("expected an I/O error, got {other:?}"),
    }
    let path = tmp("noise.bin");
    std::fs::write(&path, [0u8, 1, 2, 200, 255]).unwrap();
    assert!(matches!(io::open(&path), Err(io::OpenError::UnknownFormat)));
    let path = tmp("bad.aedat4");
    std::fs::write(&path, b"#!AER-DAT9.9\r\n\0\0\0\0").unwrap();
    assert!(matches!(io::open(&path), Err(io::OpenError::Header(_))));
}

#[test]
fn the_time_order_and_values_survive_evt_wraps() {
    // EVT 2.0 keeps 34 bits of time and EVT 3.0 24: a stream crossing both wraps reads back
    // exactly (the decoders count the loops).
    let events: Vec<Event> = (0..4000)
        .map(|i| {
            Event::new(
                Timestamp(i * 5_000_000),
                (i % 300) as u16,
                (i % 200) as u16,
                i % 2 == 0,
            )
        })
        .collect();
    assert!(events.last().unwrap().t.0 > 1 << 34);
    let sensor = SensorSize::new(300, 200).unwrap();
    for evt3 in [false, true] {
        let mut bytes = Vec::new();
        if evt3 {
            let mut w = Evt3Writer::new(&mut bytes, sensor).unwrap();
            w.write_events(&events).unwrap();
        } else {
            let mut w = Evt2Writer::new(&mut bytes, sensor).unwrap();
            w.write_events(&events).unwrap();
        }
        let format = if evt3 { Format::Evt3 } else { Format::Evt2 };
        let r = Recording::from_reader(Box::new(Cursor::new(bytes)), format, InvalidPolicy::Reject)
            .unwrap();
        assert_eq!(read_all(r).events, events, "{format}");
    }
}
