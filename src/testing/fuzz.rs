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

/// Planar SLAM logs (JSON): reading never panics, and a log that reads writes back to text
/// that reads to the identical log.
pub fn planar_log(data: &[u8]) {
    use crate::sim::planar::PlanarLog;
    if let Ok(log) = PlanarLog::from_json(data) {
        let text = log.to_json();
        let again = PlanarLog::from_json(text.as_bytes()).expect("written log must read");
        assert_eq!(again, log);
    }
}
