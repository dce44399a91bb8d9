//! The command line's feature and intrusion paths: corner detectors as the last stage, the
//! `intrusion` preset with `--detections`, `sim scene`, `render detections`. The line formats
//! are used by scripts outside the project: these tests pin them.

mod common;

use std::path::PathBuf;

use common::{evstream, stderr};
use evstream::event::SensorSize;
use evstream::features::fa_harris::{FaHarris, FaHarrisParams};
use evstream::io::ecd::EcdReader;
use evstream::metrics::detection::parse_detections;
use evstream::stage::run_to_end;
use serde_json::Value;

fn tmp(name: &str) -> PathBuf {
    common::tmp_dir("cli-features").join(name)
}

#[test]
fn a_detector_as_last_stage_outputs_its_corners() {
    let out = tmp("corners.txt");
    let o = evstream(&[
        "run",
        "--pipeline",
        "fa_harris",
        "--output",
        out.to_str().unwrap(),
        "--stats-json",
        "-",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let written: Vec<_> = EcdReader::open(&out)
        .unwrap()
        .flat_map(Result::unwrap)
        .collect();
    let events = common::slice("shapes_rotation");
    let expected = run_to_end(
        &mut FaHarris::new(SensorSize::DAVIS240, FaHarrisParams::default()).unwrap(),
        &events,
    );
    assert_eq!(written, expected);
    assert!(!written.is_empty());
    let stats: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(stats["stages"][0]["name"], "fa_harris");
    assert_eq!(stats["stages"][0]["out"], expected.len() as u64);
    assert!(stats.get("detections").is_none());
}

#[test]
fn sim_scene_then_intrusion_with_detections() {
    let dir = tmp("scene");
    let o = evstream(&[
        "sim",
        "scene",
        "--seed",
        "3",
        "--out",
        dir.to_str().unwrap(),
        "--sensor",
        "160x120",
        "--duration-ms",
        "450",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let labels_text = std::fs::read_to_string(dir.join("labels.txt")).unwrap();
    let labels = parse_detections(&labels_text).unwrap();
    // One label time per 100 ms: 0.1, 0.2, 0.3, 0.4.
    let mut times: Vec<i64> = labels.iter().map(|d| d.t.0).collect();
    times.dedup();
    assert_eq!(times, [100_000, 200_000, 300_000, 400_000]);
    for line in labels_text.lines() {
        let f: Vec<&str> = line.split(' ').collect();
        assert!(f.len() == 2 && f[1] == "none" || f.len() == 6, "{line}");
    }
    assert!(
        labels.iter().any(|d| d.intruder.is_some()),
        "seed 3 has an intruder"
    );

    let det = dir.join("det.txt");
    let events = dir.join("events.txt");
    let o = evstream(&[
        "run",
        events.to_str().unwrap(),
        "--sensor",
        "160x120",
        "--pipeline",
        "intrusion",
        "--detections",
        det.to_str().unwrap(),
        "--stats-json",
        "-",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&det).unwrap();
    let d = parse_detections(&text).unwrap();
    let mut dt: Vec<i64> = d.iter().map(|d| d.t.0).collect();
    dt.dedup();
    // Every 100 ms of event time from the first window to the last (the stream ends < 0.45 s).
    assert_eq!(dt, [100_000, 200_000, 300_000, 400_000, 500_000]);
    for line in text.lines() {
        let f: Vec<&str> = line.split(' ').collect();
        assert!(f.len() == 2 && f[1] == "none" || f.len() == 6, "{line}");
        assert_eq!(f[0].split('.').nth(1).map(str::len), Some(6), "{line}");
    }
    let stats: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(stats["stages"][0]["name"], "intrusion");
    assert_eq!(stats["detections"]["reports"], 5);
    assert_eq!(
        stats["detections"]["intruders"],
        d.iter().filter(|d| d.intruder.is_some()).count() as u64
    );
    assert_eq!(stats["detections"]["file"], det.to_str().unwrap());
    // All the old fields are still there.
    for key in [
        "input_events",
        "wall_s",
        "events_per_s",
        "stages",
        "output_events",
        "skipped",
    ] {
        assert!(stats.get(key).is_some(), "{key}");
    }

    // The same pipeline behind a queue (threaded host) writes the same detections.
    let det2 = dir.join("det2.txt");
    let o = evstream(&[
        "run",
        events.to_str().unwrap(),
        "--sensor",
        "160x120",
        "--pipeline",
        "intrusion",
        "--queue",
        "block:4096",
        "--packet",
        "777",
        "--detections",
        det2.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(std::fs::read_to_string(&det2).unwrap(), text);
    // After another stage: the chain runs first, the detections still come out.
    let o = evstream(&[
        "run",
        events.to_str().unwrap(),
        "--sensor",
        "160x120",
        "--pipeline",
        "baf(window_us=100000) -> intrusion",
        "--detections",
        det2.to_str().unwrap(),
        "--stats-json",
        "-",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let stats: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(stats["stages"][1]["name"], "intrusion");
    assert_eq!(stats["detections"]["reports"], 5);

    // Render it.
    let png = dir.join("render.png");
    let o = evstream(&[
        "render",
        "detections",
        events.to_str().unwrap(),
        "--sensor",
        "160x120",
        "--labels",
        dir.join("labels.txt").to_str().unwrap(),
        "--out",
        png.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    assert_eq!(u32::from_be_bytes(bytes[16..20].try_into().unwrap()), 320);
}

#[test]
fn detections_need_an_intrusion_pipeline_and_parameters_are_checked() {
    let o = evstream(&[
        "run",
        "--pipeline",
        "baf",
        "--detections",
        tmp("x.txt").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("intrusion"), "{}", stderr(&o));
    let o = evstream(&[
        "run",
        "--pipeline",
        "intrusion(apm_omega=2)",
        "--detections",
        tmp("y.txt").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let o = evstream(&["run", "--pipeline", "intrusion(nonsense=1)"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    // Without --detections the preset still reports detections in the stats.
    let o = evstream(&["run", "--pipeline", "intrusion", "--stats-json", "-"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let stats: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(stats["detections"]["reports"].as_u64().unwrap() >= 1);
    assert!(stats["detections"]["file"].is_null());
}

#[test]
fn stages_lists_the_feature_stages() {
    let o = evstream(&["stages"]);
    let text = String::from_utf8_lossy(&o.stdout);
    for name in [
        "fa_harris",
        "arc_star",
        "tracker",
        "apm",
        "cluster",
        "intrusion",
        "apm_omega",
    ] {
        assert!(text.contains(name), "{name}");
    }
}
