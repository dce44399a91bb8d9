//! The fuzz targets' bodies over the committed seed corpus (`fuzz/corpus/<target>/`), plus
//! a deterministic batch of mutated inputs, so that `cargo test` checks what the fuzzers check.

use std::path::Path;

use evstream::rng::SeededRng;
use evstream::testing::fuzz;

fn corpus(target: &str) -> Vec<Vec<u8>> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fuzz/corpus")
        .join(target);
    let mut inputs: Vec<Vec<u8>> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|entry| std::fs::read(entry.unwrap().path()).unwrap())
        .collect();
    assert!(!inputs.is_empty(), "empty corpus for {target}");
    inputs.sort();
    inputs
}

/// The corpus, then each input with a few bytes flipped, inserted and deleted.
fn with_mutations(inputs: Vec<Vec<u8>>, seed: u64) -> Vec<Vec<u8>> {
    let mut rng = SeededRng::new(seed);
    let mut all = inputs.clone();
    for input in &inputs {
        for _ in 0..64 {
            let mut m = input.clone();
            for _ in 0..1 + rng.below(4) {
                let pos = rng.below(m.len() as u64 + 1) as usize;
                match rng.below(3) {
                    0 if pos < m.len() => m[pos] = rng.next_u64() as u8,
                    1 => m.insert(pos, b" .-e0123456789\n(),=x"[rng.below(20) as usize]),
                    _ if pos < m.len() => {
                        m.remove(pos);
                    }
                    _ => {}
                }
            }
            all.push(m);
        }
    }
    all
}

#[test]
fn ecd_events_corpus() {
    for input in with_mutations(corpus("ecd_events"), 1) {
        fuzz::ecd_events(&input);
    }
}

#[test]
fn timestamp_text_corpus() {
    for input in with_mutations(corpus("timestamp_text"), 2) {
        fuzz::timestamp_text(&input);
    }
}

#[test]
fn pipeline_spec_corpus() {
    for input in with_mutations(corpus("pipeline_spec"), 3) {
        fuzz::pipeline_spec(&input);
    }
}

#[test]
fn evt2_decoder_corpus() {
    for input in with_mutations(corpus("evt2_decoder"), 4) {
        fuzz::evt2_decoder(&input);
    }
}

#[test]
fn evt3_decoder_corpus() {
    for input in with_mutations(corpus("evt3_decoder"), 5) {
        fuzz::evt3_decoder(&input);
    }
}

#[test]
fn dat_decoder_corpus() {
    for input in with_mutations(corpus("dat_decoder"), 6) {
        fuzz::dat_decoder(&input);
    }
}

#[test]
fn aedat4_decoder_corpus() {
    for input in with_mutations(corpus("aedat4_decoder"), 7) {
        fuzz::aedat4_decoder(&input);
    }
}

#[test]
fn csv_events_corpus() {
    for input in with_mutations(corpus("csv_events"), 8) {
        fuzz::csv_events(&input);
    }
}
