//! Bodies of the fuzz targets in `fuzz/`. Each takes arbitrary bytes, must never panic, and
//! checks an invariant on top; `tests/fuzz_corpus.rs` runs them over the committed seed corpus.

use crate::event::{InvalidPolicy, SensorSize, Timestamp};
use crate::io::ecd::EventLineParser;
use crate::io::text::LineDecoder;
use crate::spec::{BuildContext, Registry};

/// ECD event text: decoding the bytes whole and in two chunks split at a data-derived position
/// gives the same events and the same error, under both policies.
pub fn ecd_events(data: &[u8]) {
    let split = if data.is_empty() {
        0
    } else {
        usize::from(data[0]) * 7919 % (data.len() + 1)
    };
    for policy in [InvalidPolicy::Reject, InvalidPolicy::Skip] {
        let whole = decode(data, &[], policy);
        let cut = decode(data, &[split], policy);
        assert_eq!(whole, cut, "split at {split} changes the decoding");
        let thirds = decode(data, &[data.len() / 3, 2 * data.len() / 3], policy);
        assert_eq!(whole, thirds, "three chunks change the decoding");
    }
}

type Decoded = (Vec<crate::event::Event>, Option<crate::io::TextError>, u64);

fn decode(data: &[u8], cuts: &[usize], policy: InvalidPolicy) -> Decoded {
    let mut d = LineDecoder::new(EventLineParser, policy);
    let mut out = Vec::new();
    let mut prev = 0;
    for &c in cuts.iter().chain(std::iter::once(&data.len())) {
        if let Err(e) = d.feed(&data[prev..c], &mut out) {
            return (out, Some(e), d.skipped());
        }
        prev = c;
    }
    let err = d.finish(&mut out).err();
    (out, err, d.skipped())
}

/// Decimal seconds: parsing never panics, and whatever parses prints back to text that parses
/// to the same timestamp.
pub fn timestamp_text(data: &[u8]) {
    if let Ok(t) = Timestamp::parse_seconds_bytes(data) {
        let printed = t.to_string();
        assert_eq!(Timestamp::parse_seconds(&printed), Ok(t), "{printed}");
    }
}

/// Pipeline specs: parsing and building never panic, and a spec that parses prints to a form
/// that parses to the same stages.
pub fn pipeline_spec(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(spec) = crate::spec::parse(text) {
        let again = crate::spec::parse(&spec.to_string()).expect("printed spec must parse");
        assert_eq!(again.stages.len(), spec.stages.len());
        for (a, b) in again.stages.iter().zip(&spec.stages) {
            assert_eq!((&a.name, &a.params), (&b.name, &b.params));
        }
        let ctx = BuildContext {
            sensor: SensorSize::DAVIS240,
        };
        let _ = Registry::standard().build(&spec, &ctx);
    }
}

/// A decoding, comparable bit for bit (IMU values may be NaN, which `==` never equals).
type Bits = (
    Vec<crate::event::Event>,
    Vec<(i64, [u64; 6])>,
    Vec<crate::io::Trigger>,
    Vec<crate::io::FrameInfo>,
    Option<crate::io::DecodeError>,
);

fn bits((p, e): (crate::io::Packet, Option<crate::io::DecodeError>)) -> Bits {
    let imu = p
        .imu
        .iter()
        .map(|s| {
            let v = [
                s.accel.x, s.accel.y, s.accel.z, s.gyro.x, s.gyro.y, s.gyro.z,
            ];
            (s.t.0, v.map(f64::to_bits))
        })
        .collect();
    (p.events, imu, p.triggers, p.frames, e)
}

/// Decodes `data` whole, in two chunks split at a data-derived position, in three equal chunks,
/// and byte by byte for short inputs: all must give the same items and the same error.
fn split_invariant<D: crate::io::Decoder>(data: &[u8], make: impl Fn() -> D) {
    let decode_split = |d, data, cuts: &[usize]| bits(crate::io::decode_split(d, data, cuts));
    let split = if data.is_empty() {
        0
    } else {
        usize::from(data[data.len() / 2]) * 7919 % (data.len() + 1)
    };
    let whole = decode_split(make(), data, &[]);
    assert_eq!(
        decode_split(make(), data, &[split]),
        whole,
        "split at {split} changes the decoding"
    );
    let thirds = [data.len() / 3, 2 * data.len() / 3];
    assert_eq!(decode_split(make(), data, &thirds), whole, "three chunks");
    if data.len() <= 256 {
        let bytes: Vec<usize> = (1..data.len()).collect();
        assert_eq!(decode_split(make(), data, &bytes), whole, "byte by byte");
    }
    if let Some(e) = whole.4 {
        assert!(
            e.offset <= data.len() as u64,
            "error offset past the input: {e}"
        );
    }
}

/// EVT 2.0 bytes (header optional): no panic; split invariance.
pub fn evt2_decoder(data: &[u8]) {
    split_invariant(data, crate::io::prophesee::Evt2Decoder::new);
}

/// EVT 3.0 bytes (header optional): no panic; split invariance.
pub fn evt3_decoder(data: &[u8]) {
    split_invariant(data, crate::io::prophesee::Evt3Decoder::new);
}

/// DAT bytes: no panic; split invariance.
pub fn dat_decoder(data: &[u8]) {
    split_invariant(data, crate::io::prophesee::DatDecoder::new);
}

/// A valid AEDAT4 header (uncompressed packets; streams 0 events, 1 IMU, 2 triggers, 3 frames,
/// 4 of an unknown type) so that the fuzzer reaches packet and flatbuffer parsing.
fn aedat4_prefix() -> Vec<u8> {
    use crate::io::aedat4::{Compression, StreamInfo};
    let streams: Vec<StreamInfo> = ["EVTS", "IMUS", "TRIG", "FRME", "POSE"]
        .iter()
        .enumerate()
        .map(|(i, ty)| StreamInfo {
            id: i as i32,
            type_identifier: ty.to_string(),
            sensor: Some(SensorSize::DAVIS346),
            ..StreamInfo::default()
        })
        .collect();
    crate::io::aedat4::file_header(&streams, Compression::None)
}

/// AEDAT4 bytes, as given and after a valid header: no panic; split invariance.
pub fn aedat4_decoder(data: &[u8]) {
    split_invariant(data, crate::io::aedat4::Aedat4Decoder::new);
    thread_local! {
        static PREFIX: Vec<u8> = aedat4_prefix();
    }
    let mut with_header = PREFIX.with(Clone::clone);
    with_header.extend_from_slice(data);
    split_invariant(&with_header, crate::io::aedat4::Aedat4Decoder::new);
}

/// CSV event text: no panic; whole and split decoding agree under both policies.
pub fn csv_events(data: &[u8]) {
    use crate::io::csv::CsvParser;
    let split = if data.is_empty() {
        0
    } else {
        usize::from(data[0]) * 7919 % (data.len() + 1)
    };
    for policy in [InvalidPolicy::Reject, InvalidPolicy::Skip] {
        let run = |cuts: &[usize]| {
            let mut d = LineDecoder::new(CsvParser::default(), policy);
            let mut out = Vec::new();
            let mut prev = 0;
            for &c in cuts.iter().chain(std::iter::once(&data.len())) {
                if let Err(e) = d.feed(&data[prev..c], &mut out) {
                    return (out, Some(e), d.skipped());
                }
                prev = c;
            }
            let e = d.finish(&mut out).err();
            (out, e, d.skipped())
        };
        assert_eq!(run(&[split]), run(&[]), "split at {split}");
    }
}
