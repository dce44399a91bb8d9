//! iniVation AEDAT 4.0.
//!
//! A file is `#!AER-DAT4.0\r\n`, a size-prefixed `IOHeader` flatbuffer (compression, position of
//! the data table, and an XML description of the streams), then packets: `i32` stream id,
//! `i32` size, and `size` bytes of a size-prefixed flatbuffer (`EventPacket` `EVTS`,
//! `IMUPacket` `IMUS`, `TriggerPacket` `TRIG`, `Frame` `FRME`, …), compressed as one LZ4 or
//! Zstandard frame per packet when the header says so; last, the data table (`FTAB`), an index
//! for seeking. (iniVation, *AEDAT 4.0* file format documentation; dv-processing
//! `include/dv-processing/io/` and its `.fbs` schemas.)
//!
//! Timestamps are µs since the Unix epoch (`int64`). IMU samples are stored in g (accelerometer)
//! and °/s (gyroscope) as `f32`: the decoder converts them to m/s² (1 g = 9.80665 m/s², the
//! standard gravity that defines the unit) and rad/s.

mod decoder;
pub mod description;
mod flatbuf;
mod writer;

pub use decoder::{Aedat4Decoder, Aedat4Header, PacketCounts};
pub use description::StreamInfo;
#[cfg(feature = "testing")]
pub(crate) use writer::file_header;
pub use writer::{Aedat4Options, Aedat4Writer, EVENTS_PER_PACKET, IMU_PER_PACKET};

/// The first bytes of every AEDAT 4.0 file.
pub const MAGIC: &[u8; 14] = b"#!AER-DAT4.0\r\n";
/// The largest header accepted, bytes.
pub const MAX_HEADER: usize = 16 << 20;
/// The largest packet accepted, compressed or decompressed, bytes.
pub const MAX_PACKET: usize = 64 << 20;
/// Standard gravity, m/s² per g.
pub const G: f64 = 9.80665;

/// How the packets of a file are compressed (`dv::CompressionType`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[repr(i32)]
pub enum Compression {
    /// Uncompressed.
    None = 0,
    /// One LZ4 frame per packet.
    #[default]
    Lz4 = 1,
    /// LZ4 at a high compression level (same frames).
    Lz4High = 2,
    /// One Zstandard frame per packet.
    Zstd = 3,
    /// Zstandard at a high compression level (same frames).
    ZstdHigh = 4,
}

impl Compression {
    /// The description's `compression` attribute.
    pub fn attribute(self) -> &'static str {
        match self {
            Compression::None => "NONE",
            Compression::Lz4 | Compression::Lz4High => "LZ4",
            Compression::Zstd | Compression::ZstdHigh => "ZSTD",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::event::{Event, ImuSample, SensorSize, Timestamp};
    use crate::io::{DecodeErrorKind, Decoder, Packet, decode_split};
    use nalgebra::Vector3;
    use proptest::prelude::*;
    use std::io::Cursor;

    fn sample_events(n: usize) -> Vec<Event> {
        (0..n)
            .map(|i| {
                Event::new(
                    Timestamp(1_600_000_000_000_000 + (i as i64) * 7),
                    (i * 31 % 346) as u16,
                    (i * 17 % 260) as u16,
                    i % 3 == 0,
                )
            })
            .collect()
    }

    fn write(events: &[Event], imu: &[ImuSample], compression: Compression) -> Vec<u8> {
        let options = Aedat4Options {
            compression,
            imu: true,
            ..Aedat4Options::default()
        };
        let mut w =
            Aedat4Writer::new(Cursor::new(Vec::new()), SensorSize::DAVIS346, options).unwrap();
        w.write_events(&events[..events.len() / 2]).unwrap();
        w.write_imu(imu).unwrap();
        w.write_events(&events[events.len() / 2..]).unwrap();
        w.finish().unwrap().into_inner()
    }

    fn imu_samples() -> Vec<ImuSample> {
        (0..50)
            .map(|i| {
                ImuSample::new(
                    Timestamp(1_600_000_000_000_000 + i * 1000),
                    Vector3::new(0.1 * i as f64, -G, 0.5),
                    Vector3::new(0.01, -0.02 * i as f64, 3.0),
                )
            })
            .collect()
    }

    #[test]
    fn write_then_read_is_identity_for_every_compression() {
        let events = sample_events(20_000);
        let imu = imu_samples();
        for compression in [Compression::None, Compression::Lz4, Compression::Zstd] {
            let bytes = write(&events, &imu, compression);
            let (out, err) = decode_split(Aedat4Decoder::new(), &bytes, &[1000, 50_000]);
            assert_eq!(err, None, "{compression:?}");
            assert_eq!(out.events, events, "{compression:?}");
            assert_eq!(out.imu.len(), imu.len());
            for (a, b) in out.imu.iter().zip(&imu) {
                assert_eq!(a.t, b.t);
                // Stored as f32 in g and °/s.
                assert!((a.accel - b.accel).norm() < 1e-5 * (1.0 + b.accel.norm()));
                assert!((a.gyro - b.gyro).norm() < 1e-5 * (1.0 + b.gyro.norm()));
            }
            let mut d = Aedat4Decoder::new();
            d.feed(&bytes[..200], &mut Packet::new()).unwrap_or(());
            let mut d2 = Aedat4Decoder::new();
            d2.feed(&bytes, &mut Packet::new()).unwrap();
            assert_eq!(d2.sensor(), Some(SensorSize::DAVIS346));
            assert_eq!(d2.header().unwrap().compression, compression);
            assert!(d2.header().unwrap().data_table_position > 0);
        }
    }

    #[test]
    fn faults_are_typed_errors_after_the_good_packets() {
        let events = sample_events(30_000);
        let bytes = write(&events, &[], Compression::Lz4);
        // Truncated inside a packet: the packets before it are delivered.
        let (out, err) = decode_split(Aedat4Decoder::new(), &bytes[..bytes.len() / 2], &[]);
        assert!(!out.events.is_empty() && out.events.len() < events.len());
        assert_eq!(out.events[..], events[..out.events.len()]);
        assert_eq!(err.unwrap().kind, DecodeErrorKind::Truncated);
        // Bad magic.
        let (_, err) = decode_split(Aedat4Decoder::new(), b"#!AER-DAT3.1\r\nxxxx", &[]);
        assert_eq!(err.unwrap().kind, DecodeErrorKind::BadMagic);
        // Corrupt compressed data in the second packet.
        let mut bad = bytes.clone();
        let first = 14 + 4 + u32::from_le_bytes(bad[14..18].try_into().unwrap()) as usize;
        let size = i32::from_le_bytes(bad[first + 4..first + 8].try_into().unwrap()) as usize;
        let second = first + 8 + size;
        for b in &mut bad[second + 20..second + 60] {
            *b ^= 0x5a;
        }
        let (out, err) = decode_split(Aedat4Decoder::new(), &bad, &[]);
        assert_eq!(out.events.len(), EVENTS_PER_PACKET);
        let err = err.unwrap();
        assert_eq!(err.offset, second as u64);
        assert!(matches!(
            err.kind,
            DecodeErrorKind::Decompress(_) | DecodeErrorKind::Flatbuffer(_)
        ));
        // A packet of an undeclared stream.
        let mut bad = bytes.clone();
        bad[second..second + 4].copy_from_slice(&7i32.to_le_bytes());
        let (_, err) = decode_split(Aedat4Decoder::new(), &bad, &[]);
        assert_eq!(err.unwrap().kind, DecodeErrorKind::UnknownStream(7));
    }

    #[test]
    fn reads_the_bundled_dv_recording() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/data/aedat4/davis346_short.aedat4"
        );
        let bytes = std::fs::read(path).unwrap();
        let (out, err) = decode_split(Aedat4Decoder::new(), &bytes, &[]);
        assert_eq!(err, None);
        // Counts as dv-processing and faery read them (scripts/check_formats.py).
        assert_eq!(
            (
                out.events.len(),
                out.imu.len(),
                out.triggers.len(),
                out.frames.len()
            ),
            (6676, 160, 17, 4)
        );
        // At rest the accelerometer reads about 1 g.
        let a = out.imu[0].accel.norm();
        assert!((a - G).abs() < 0.5, "{a}");
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]
        #[test]
        fn any_split_of_a_real_file_gives_the_same_items_and_error(
            cuts in proptest::collection::vec(0usize..429_366, 1..8),
            end in 0usize..429_366,
        ) {
            let path = concat!(env!("CARGO_MANIFEST_DIR"), "/data/aedat4/davis346_short.aedat4");
            let bytes = std::fs::read(path).unwrap();
            let bytes = &bytes[..end.max(1)];
            let mut cuts = cuts;
            cuts.sort();
            let whole = decode_split(Aedat4Decoder::new(), bytes, &[]);
            prop_assert_eq!(decode_split(Aedat4Decoder::new(), bytes, &cuts), whole);
        }
    }
}

#[cfg(test)]
mod lz4_frames {
    use std::io::{Read, Write};

    #[test]
    fn a_packet_is_one_lz4_frame_and_bytes_after_it_are_ignored() {
        use lz4_flex::frame::{BlockSize, FrameDecoder, FrameEncoder, FrameInfo};
        let data = vec![7u8; 300_000];
        let mut body = Vec::new();
        for size in [BlockSize::Max64KB, BlockSize::Max256KB, BlockSize::Max64KB] {
            let mut e = FrameEncoder::with_frame_info(FrameInfo::new().block_size(size), &mut body);
            e.write_all(&data).unwrap();
            e.finish().unwrap();
        }
        let mut out = Vec::new();
        FrameDecoder::new(&body[..]).read_to_end(&mut out).unwrap();
        // dv-processing writes one frame per packet; lz4_flex stops at the end of the first.
        assert_eq!(out.len(), data.len());
    }
}
