//! The `evstream` command line, end to end. Its flags and the stats JSON are used by scripts
//! outside the project: these tests pin them.

mod common;

use std::path::{Path, PathBuf};

use common::{evstream, stderr};
use evstream::event::{Event, SensorSize};
use evstream::filter::baf::{BackgroundActivity, BafParams};
use evstream::io::ecd::{EcdReader, EcdWriter};
use evstream::stage::run_to_end;
use serde_json::Value;

fn tmp(name: &str) -> PathBuf {
    common::tmp_dir("cli").join(name)
}

fn read_events(path: &Path) -> Vec<Event> {
    EcdReader::open(path)
        .unwrap()
        .flat_map(Result::unwrap)
        .collect()
}

fn baf_reference(events: &[Event], window: i64) -> Vec<Event> {
    let params = BafParams {
        window: evstream::event::TimeDelta(window),
    };
    run_to_end(
        &mut BackgroundActivity::new(SensorSize::DAVIS240, params).unwrap(),
        events,
    )
}

#[test]
fn run_without_input_processes_the_bundled_sample_and_reports_json() {
    let o = evstream(&["run", "--stats-json", "-"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let stats: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(stats["input_events"], 20_000);
    assert!(stats["wall_s"].as_f64().unwrap() > 0.0);
    assert!(stats["events_per_s"].as_f64().unwrap() > 0.0);
    let stages = stats["stages"].as_array().unwrap();
    assert_eq!(stages.len(), 1);
    let baf = &stages[0];
    assert_eq!(baf["name"], "baf");
    for key in ["in", "out", "filtered", "dropped", "busy_ns"] {
        assert!(baf[key].is_u64(), "{key} missing: {baf}");
    }
    assert_eq!(baf["in"], 20_000);
    assert_eq!(
        baf["in"].as_u64().unwrap(),
        baf["out"].as_u64().unwrap() + baf["filtered"].as_u64().unwrap()
    );
    // dv-processing keeps 16 191 of these events at its default 2000 µs window.
    assert_eq!(baf["out"], 16_191);
    assert_eq!(stats["output_events"], 16_191);
    assert_eq!(stats["sensor"], "240x180");
}

#[test]
fn run_writes_the_filtered_events_and_the_stats_file() {
    let out = tmp("boxes_out.txt");
    let json = tmp("boxes_stats.json");
    let input = format!("{}/data/ecd/boxes_rotation", env!("CARGO_MANIFEST_DIR"));
    let o = evstream(&[
        "run",
        &input,
        "--sensor",
        "240x180",
        "--pipeline",
        "baf(window_us=2000)",
        "--output",
        out.to_str().unwrap(),
        "--stats-json",
        json.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let expected = baf_reference(&common::slice("boxes_rotation"), 2000);
    assert_eq!(read_events(&out), expected);
    let stats: Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(stats["stages"][0]["out"], expected.len());
    assert_eq!(stats["pipeline"], "baf(window_us=2000)");
}

#[test]
fn stages_chain_with_arrows_or_commas() {
    let a = evstream(&[
        "run",
        "--pipeline",
        "baf -> baf(window_us=500)",
        "--stats-json",
        "-",
    ]);
    let b = evstream(&[
        "run",
        "--pipeline",
        "baf,baf(window_us=500)",
        "--stats-json",
        "-",
    ]);
    assert!(a.status.success() && b.status.success());
    let (a, b): (Value, Value) = (
        serde_json::from_slice(&a.stdout).unwrap(),
        serde_json::from_slice(&b.stdout).unwrap(),
    );
    assert_eq!(a["stages"].as_array().unwrap().len(), 2);
    assert_eq!(a["stages"][1]["out"], b["stages"][1]["out"]);
    assert_eq!(a["stages"][0]["out"], a["stages"][1]["in"]);
    let once = baf_reference(&common::slice("shapes_rotation"), 2000);
    let twice = baf_reference(&once, 500);
    assert_eq!(a["output_events"], twice.len());
}

#[test]
fn usage_errors_exit_2_with_a_pointer_to_the_problem() {
    let o = evstream(&["run", "--pipeline", "baf -> bfa"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("unknown stage `bfa`"), "{}", stderr(&o));
    let o = evstream(&["run", "--pipeline", "baf(window=3)"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("window_us"));
    let o = evstream(&["run", "--output", tmp("x.bin").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let o = evstream(&["run", "/no/such/file.txt"]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn a_malformed_line_stops_the_run_after_processing_everything_before_it() {
    let good = common::slice("shapes_rotation")[..100].to_vec();
    let input = tmp("malformed.txt");
    let mut w = EcdWriter::new(Vec::new());
    w.write_events(&good).unwrap();
    let mut bytes = w.finish().unwrap();
    bytes.extend_from_slice(b"2.5 12 oops 1\n2.6 1 1 1\n");
    std::fs::write(&input, bytes).unwrap();
    let out = tmp("malformed_out.txt");
    let o = evstream(&[
        "run",
        input.to_str().unwrap(),
        "--sensor",
        "240x180",
        "--output",
        out.to_str().unwrap(),
        "--stats-json",
        "-",
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("line 101"), "{}", stderr(&o));
    let stats: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(stats["input_events"], 100);
    assert!(stats["error"].as_str().unwrap().contains("line 101"));
    assert_eq!(read_events(&out), baf_reference(&good, 2000));

    let o = evstream(&[
        "run",
        input.to_str().unwrap(),
        "--sensor",
        "240x180",
        "--skip-invalid",
        "--stats-json",
        "-",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let stats: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(stats["input_events"], 101);
    assert_eq!(stats["skipped"]["malformed_lines"], 1);
}

#[test]
fn events_off_the_sensor_or_back_in_time_are_named() {
    let input = tmp("bad_events.txt");
    std::fs::write(&input, "1.0 1 1 1\n1.1 50 2 0\n1.05 3 3 1\n").unwrap();
    let o = evstream(&["run", input.to_str().unwrap(), "--sensor", "40x40"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("event 1: pixel (50, 2) is outside the 40x40 sensor"),
        "{}",
        stderr(&o)
    );
    let o = evstream(&["run", input.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o)
            .contains("event 2: timestamp 1.050000 s is earlier than the previous 1.100000 s"),
        "{}",
        stderr(&o)
    );
    let o = evstream(&[
        "run",
        input.to_str().unwrap(),
        "--skip-invalid",
        "--stats-json",
        "-",
    ]);
    assert!(o.status.success());
    let stats: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(stats["skipped"]["time_went_backwards"], 1);
    assert_eq!(stats["sensor"], "51x4");
}

#[test]
fn info_describes_a_recording() {
    let o = evstream(&["info"]);
    assert!(o.status.success());
    let text = String::from_utf8_lossy(&o.stdout);
    for needle in [
        "240x180",
        "events:    20000",
        "duration:  0.098595 s",
        "M ev/s",
        "ON 8560 (42.8%)",
    ] {
        assert!(text.contains(needle), "{needle} not in\n{text}");
    }
    let dir = format!("{}/data/ecd/boxes_rotation", env!("CARGO_MANIFEST_DIR"));
    let o = evstream(&["info", &dir, "--json"]);
    let info: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(info["events"], 30_000);
    assert_eq!(info["sensor"], "240x180");
    assert_eq!(
        info["on_events"].as_u64().unwrap() + info["off_events"].as_u64().unwrap(),
        30_000
    );
}

#[test]
fn stages_lists_every_stage_with_its_parameters() {
    let o = evstream(&["stages"]);
    assert!(o.status.success());
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("baf") && text.contains("window_us") && text.contains("2000"));
}

#[test]
fn sim_edges_writes_a_readable_stream() {
    let out = tmp("edges.txt");
    let o = evstream(&[
        "sim",
        "edges",
        "--sensor",
        "64x48",
        "--duration-ms",
        "50",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let events = read_events(&out);
    assert!(!events.is_empty());
    assert!(events.windows(2).all(|w| w[0].t <= w[1].t));
    assert!(events.iter().all(|e| e.x < 64 && e.y < 48));
}

#[test]
fn run_with_a_queue_reports_queues_and_latency() {
    let o = evstream(&[
        "run",
        "--realtime=4",
        "--queue",
        "drop_oldest:4096",
        "--stats-json",
        "-",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let stats: Value = serde_json::from_slice(&o.stdout).unwrap();
    let q = &stats["queues"][0];
    for key in ["name", "capacity", "accepted", "delivered", "dropped"] {
        assert!(!q[key].is_null(), "{key} missing: {q}");
    }
    assert_eq!(q["capacity"], 4096);
    assert_eq!(q["accepted"], 20_000);
    let (delivered, dropped) = (
        q["delivered"].as_u64().unwrap(),
        q["dropped"].as_u64().unwrap(),
    );
    assert_eq!(delivered + dropped, 20_000);
    assert_eq!(stats["stages"][0]["in"].as_u64().unwrap(), delivered);
    assert_eq!(stats["stages"][0]["dropped"].as_u64().unwrap(), dropped);
    for key in ["p50", "p99", "max"] {
        assert!(stats["latency_us"][key].as_f64().unwrap() >= 0.0);
    }
    assert!(stats["latency_us"]["p50"].as_f64() <= stats["latency_us"]["p99"].as_f64());
    // At 4× the recording's pace the replay takes at least a quarter of its 98.6 ms.
    assert!(stats["wall_s"].as_f64().unwrap() >= 0.024);

    let o = evstream(&["run", "--queue", "block:1000", "--stats-json", "-"]);
    let stats: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(stats["queues"][0]["dropped"], 0);
    assert_eq!(
        stats["stages"][0]["out"], 16_191,
        "a lossless queue changes nothing"
    );

    let o = evstream(&["run", "--queue", "sometimes:5"]);
    assert_eq!(o.status.code(), Some(2));
    let o = evstream(&["run", "--realtime=0"]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn info_reads_aedat4_with_its_header_sensor_and_imu() {
    let path = format!(
        "{}/data/aedat4/davis346_short.aedat4",
        env!("CARGO_MANIFEST_DIR")
    );
    let o = evstream(&["info", &path, "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let info: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(info["format"], "AEDAT 4.0");
    assert_eq!(info["sensor"], "346x260");
    assert_eq!(info["sensor_source"], "from the file's header");
    assert_eq!(info["events"], 6676);
    assert_eq!(info["imu_samples"], 160);
    assert_eq!(info["triggers"], 17);
    assert_eq!(info["frames"], 4);
}

#[test]
fn convert_chains_through_every_writer_back_to_the_same_events() {
    let original = common::slice("dynamic_rotation");
    let mut path = PathBuf::from(common::slice_path("dynamic_rotation"));
    for ext in ["aedat4", "csv", "raw", "txt"] {
        let next = tmp(&format!("chain.{ext}"));
        let o = evstream(&[
            "convert",
            path.to_str().unwrap(),
            next.to_str().unwrap(),
            "--sensor",
            "240x180",
            "--quiet",
        ]);
        assert!(o.status.success(), "{ext}: {}", stderr(&o));
        assert!(
            o.stderr.is_empty(),
            "--quiet prints nothing: {}",
            stderr(&o)
        );
        path = next;
    }
    assert_eq!(read_events(&path), original);
    let o = evstream(&[
        "convert",
        path.to_str().unwrap(),
        tmp("x.bin").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn run_reads_aedat4_and_writes_every_output_format() {
    let input = format!(
        "{}/data/aedat4/davis346_short.aedat4",
        env!("CARGO_MANIFEST_DIR")
    );
    let mut counts = vec![];
    for ext in ["txt", "csv", "raw", "aedat4"] {
        let out = tmp(&format!("run_out.{ext}"));
        let o = evstream(&[
            "run",
            &input,
            "--output",
            out.to_str().unwrap(),
            "--stats-json",
            "-",
        ]);
        assert!(o.status.success(), "{ext}: {}", stderr(&o));
        let stats: Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(stats["input_events"], 6676);
        assert_eq!(stats["sensor"], "346x260");
        let written: usize = evstream::io::open(&out)
            .unwrap()
            .map(|p| p.unwrap().events.len())
            .sum();
        assert_eq!(
            written as u64,
            stats["output_events"].as_u64().unwrap(),
            "{ext}"
        );
        counts.push(written);
    }
    assert!(counts.windows(2).all(|w| w[0] == w[1]));
}

#[test]
fn run_with_a_batcher_reports_packets_spans_and_gamma() {
    for mode in ["size:5000", "time:10ms", "auto", "asap"] {
        let o = evstream(&["run", "--batcher", mode, "--stats-json", "-"]);
        assert!(o.status.success(), "{mode}: {}", stderr(&o));
        let stats: Value = serde_json::from_slice(&o.stdout).unwrap();
        let b = &stats["batcher"];
        for key in [
            "mode",
            "packets",
            "thinned",
            "size_p50",
            "size_max",
            "input",
            "kept_fraction",
            "span_p50_us",
            "span_p99_us",
            "thinning_episodes",
            "shed",
            "gamma",
        ] {
            assert!(!b[key].is_null(), "{mode}: {key} missing: {b}");
        }
        assert_eq!(b["input"], 20_000, "{mode}");
        assert!(
            b["span_p50_us"].as_u64() <= b["span_p99_us"].as_u64(),
            "{mode}"
        );
        if mode == "time:10ms" {
            // Half-open periods: a packet's events span less than 10 ms.
            assert!(b["span_p99_us"].as_u64().unwrap() < 10_000, "{b}");
        }
    }
}
