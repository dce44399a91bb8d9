//! `evstream tune --episodes DIR --epochs N --seed S [--out FILE]`: the interface scripts outside
//! the project use (keep it): the last stdout line is an `intrusion` spec that `evstream run
//! --pipeline … --detections` runs, and its detections score what tune says they score.

mod common;

use std::path::{Path, PathBuf};
use std::process::Output;

use common::{evstream, stderr};
use evstream::metrics::detection::{Confusion, evaluate, parse_detections};

fn root() -> PathBuf {
    common::tmp_dir("tune-cli")
}

/// Two tiny episodes (one with an intruder) in the `sim scene` layout.
fn episodes(root: &Path) -> PathBuf {
    let dir = root.join("episodes");
    for seed in ["1", "2"] {
        let out = dir.join(format!("ep{seed}"));
        let o = evstream(&[
            "sim",
            "scene",
            "--seed",
            seed,
            "--sensor",
            "96x72",
            "--duration-ms",
            "600",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    dir
}

fn tune(dir: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "tune",
        "--episodes",
        dir.to_str().unwrap(),
        "--epochs",
        "2",
        "--seed",
        "5",
    ];
    args.extend_from_slice(extra);
    evstream(&args)
}

#[test]
fn the_tuned_spec_runs_and_scores_what_tune_reports() {
    let root = root();
    let dir = episodes(&root);
    let out_file = root.join("spec.txt");
    let plot = root.join("j.png");
    let o = tune(
        &dir,
        &[
            "--out",
            out_file.to_str().unwrap(),
            "--plot",
            plot.to_str().unwrap(),
            "--threads",
            "2",
        ],
    );
    let spec = printed_spec(&o);
    assert!(spec.starts_with("intrusion(tracker_n="), "{spec}");
    // Without --track-travel the spec is the one scripts have always read.
    assert!(!spec.contains("track_travel"), "{spec}");
    assert_eq!(
        std::fs::read_to_string(&out_file).unwrap(),
        format!("{spec}\n")
    );
    let png = std::fs::read(&plot).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    // Progress on stderr: one line per epoch and the confusion of the result.
    let err = stderr(&o);
    assert_eq!(err.lines().filter(|l| l.starts_with("epoch ")).count(), 2);
    // `run` with the printed spec, per episode, scores what tune reports.
    assert_eq!(score(&root, &dir, &spec), reported(&o));

    // Same seed, another thread count: the same spec.
    let again = tune(&dir, &["--threads", "1"]);
    assert_eq!(printed_spec(&again), spec);
}

/// The confusion `tune` reports on stderr for its best parameters.
/// The tuned spec: the last line of a successful run's stdout.
fn printed_spec(o: &Output) -> String {
    assert!(o.status.success(), "{}", stderr(o));
    let stdout = String::from_utf8(o.stdout.clone()).unwrap();
    stdout.lines().last().unwrap().to_string()
}

fn reported(o: &Output) -> Confusion {
    let err = stderr(o);
    let summary = err
        .lines()
        .find(|l| l.contains("best on the training episodes"))
        .unwrap();
    let field = |name: &str| -> u64 {
        let rest = &summary[summary.find(&format!(" {name} ")).unwrap() + name.len() + 2..];
        rest.split_whitespace().next().unwrap().parse().unwrap()
    };
    Confusion {
        tp: field("TP"),
        fp: field("FP"),
        tn: field("TN"),
        fn_: field("FN"),
    }
}

/// `run` with `spec` on both episodes, scored against their labels.
fn score(root: &Path, dir: &Path, spec: &str) -> Confusion {
    let mut total = Confusion::default();
    for ep in ["ep1", "ep2"] {
        let det = root.join(format!("{ep}.det"));
        let o = evstream(&[
            "run",
            dir.join(ep).to_str().unwrap(),
            "--pipeline",
            spec,
            "--detections",
            det.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let reports = parse_detections(&std::fs::read_to_string(&det).unwrap()).unwrap();
        let labels =
            parse_detections(&std::fs::read_to_string(dir.join(ep).join("labels.txt")).unwrap())
                .unwrap();
        total += evaluate(&labels, &reports, 30.0);
    }
    total
}

#[test]
fn a_fixed_track_travel_is_carried_into_the_spec_that_runs() {
    let root = common::tmp_dir("tune-cli-travel");
    let dir = episodes(&root);
    let o = tune(&dir, &["--track-travel", "3", "--threads", "2"]);
    let spec = printed_spec(&o);
    assert!(spec.ends_with(", track_travel=3)"), "{spec}");
    assert_eq!(score(&root, &dir, &spec), reported(&o));
}

#[test]
fn fixed_base_parameters_are_carried_into_the_spec_that_runs() {
    let root = common::tmp_dir("tune-cli-base");
    let dir = episodes(&root);
    let o = tune(
        &dir,
        &[
            "--base",
            "intrusion(threshold=6, min_tracks=2, track_travel=2, apm_l=7)",
            "--start",
            "defaults",
            "--threads",
            "2",
        ],
    );
    let spec = printed_spec(&o);
    assert!(spec.starts_with("intrusion(tracker_n="), "{spec}");
    assert!(
        spec.ends_with(", threshold=6, min_tracks=2, track_travel=2)"),
        "{spec}"
    );
    assert_eq!(score(&root, &dir, &spec), reported(&o));
    // A non-zero --track-travel overrides the base's.
    let o = tune(
        &dir,
        &["--base", "intrusion(track_travel=2)", "--track-travel", "4"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let stdout = String::from_utf8(o.stdout).unwrap();
    assert!(stdout.trim_end().ends_with(", track_travel=4)"), "{stdout}");
    // Bad bases are usage errors that say what is wrong.
    for (base, says) in [
        ("apm(l=5)", "intrusion"),
        ("intrusion(bogus=1)", "bogus"),
        ("intrusion(gate=-1)", "gate"),
        ("intrusion(", "--base"),
    ] {
        let o = tune(&dir, &["--base", base]);
        assert_eq!(o.status.code(), Some(2), "{base}: {}", stderr(&o));
        assert!(stderr(&o).contains(says), "{base}: {}", stderr(&o));
    }
}

#[test]
fn bad_input_is_a_clear_error() {
    let root = root();
    let missing = root.join("nothing-here");
    let o = tune(&missing, &[]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("not a directory"));
    let empty = root.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let o = tune(&empty, &[]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("no episode"), "{}", stderr(&o));
    let broken = root.join("broken");
    std::fs::create_dir_all(broken.join("a")).unwrap();
    std::fs::write(broken.join("a").join("events.txt"), "0.1 1 1 1\n").unwrap();
    let o = tune(&broken, &[]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("labels.txt"), "{}", stderr(&o));
    let o = tune(&empty, &["--eta", "2"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("eta"), "{}", stderr(&o));
    for travel in ["-1", "NaN", "inf"] {
        let o = tune(&empty, &["--track-travel", travel]);
        assert_eq!(o.status.code(), Some(2), "{travel}: {}", stderr(&o));
        assert!(stderr(&o).contains("track_travel"), "{}", stderr(&o));
    }
}
