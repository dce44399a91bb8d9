//! `evstream slam` and `evstream sim planar` end to end. The slam command's flags and JSON
//! fields are used by scripts outside the project: these tests pin them.

mod common;

use std::path::PathBuf;
use std::process::Output;

use common::evstream;
use evstream::sim::planar::{PlanarLog, Scenario};
use serde_json::Value;

fn tmp(name: &str) -> PathBuf {
    common::tmp_dir("cli-slam").join(name)
}

fn bundled() -> String {
    format!(
        "{}/data/planar_slam/generated_30x60_seed1.json",
        env!("CARGO_MANIFEST_DIR")
    )
}

fn report(o: &Output) -> Value {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8(o.stdout.clone()).unwrap();
    assert_eq!(
        text.lines().count(),
        1,
        "one JSON object on one line: {text}"
    );
    serde_json::from_str(&text).unwrap()
}

#[test]
fn the_bundled_log_is_what_the_generator_writes() {
    let scenario = Scenario {
        path_length: 30.0,
        landmarks: 12,
        dt: 0.1,
        observe_every: 1,
        ..Scenario::table3_30x60()
    };
    let want = scenario.generate(1).unwrap().to_json();
    assert_eq!(std::fs::read_to_string(bundled()).unwrap(), want);
    let out = tmp("gen.json");
    let o = evstream(&[
        "sim",
        "planar",
        "--world",
        "30x60-300m",
        "--path-length",
        "30",
        "--landmarks",
        "12",
        "--dt",
        "0.1",
        "--observe-every",
        "1",
        "--seed",
        "1",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read_to_string(&out).unwrap(), want);
}

#[test]
fn slam_prints_the_documented_fields_for_every_algorithm() {
    let log = PlanarLog::from_json(&std::fs::read(bundled()).unwrap()).unwrap();
    let mut seen: Vec<u32> = log
        .steps
        .iter()
        .flat_map(|s| s.z.iter().map(|o| o.id))
        .collect();
    seen.sort();
    seen.dedup();
    for algo in ["fs1", "fs2", "hinf", "pso-hinf"] {
        let r = report(&evstream(&[
            "slam",
            &bundled(),
            "--algo",
            algo,
            "--particles",
            "8",
            "--seed",
            "3",
        ]));
        let rmse = r["pos_rmse"].as_f64().unwrap();
        assert!(rmse > 0.0 && rmse < 1.0, "{algo}: {r}");
        assert!(r["yaw_rmse_deg"].as_f64().unwrap() >= 0.0);
        assert_eq!(r["steps"], 600);
        assert!(r["wall_s"].as_f64().unwrap() > 0.0);
        assert_eq!(r["algo"], algo);
        assert_eq!(r["particles"], 8);
        assert_eq!(r["seed"], 3);
        assert_eq!(r["landmarks_mapped"], seen.len());
        assert_eq!(r["observations"], 2035);
        assert!(r["dead_reckoning_rmse"].as_f64().unwrap() > 0.0);
        let hinf = r["hinf_updates"].as_u64().unwrap();
        assert_eq!(hinf > 0, algo.contains("hinf"), "{algo}: {r}");
    }
}

#[test]
fn slam_is_reproducible_and_matches_the_library() {
    let a = report(&evstream(&[
        "slam",
        &bundled(),
        "--algo",
        "fs2",
        "--particles",
        "6",
        "--seed",
        "9",
    ]));
    let b = report(&evstream(&[
        "slam",
        &bundled(),
        "--algo",
        "fs2",
        "--particles",
        "6",
        "--seed",
        "9",
    ]));
    assert_eq!(a["pos_rmse"], b["pos_rmse"]);
    assert_eq!(a["yaw_rmse_deg"], b["yaw_rmse_deg"]);
    let log = PlanarLog::from_json(&std::fs::read(bundled()).unwrap()).unwrap();
    let run = evstream::sim::planar::replay(
        &log,
        log.filter_params(evstream::estimate::fastslam::Algorithm::FastSlam2, 6),
        9,
    )
    .unwrap();
    assert_eq!(a["pos_rmse"].as_f64().unwrap(), run.position_rmse(&log));
    assert_eq!(
        a["yaw_rmse_deg"].as_f64().unwrap(),
        run.yaw_rmse(&log).to_degrees()
    );
}

#[test]
fn slam_writes_the_trajectory() {
    let traj = tmp("traj.csv");
    let r = report(&evstream(&[
        "slam",
        &bundled(),
        "--algo",
        "fs1",
        "--particles",
        "5",
        "--seed",
        "1",
        "--trajectory",
        traj.to_str().unwrap(),
    ]));
    let text = std::fs::read_to_string(&traj).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("t,x,y,yaw,x_true,y_true,yaw_true"));
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 601, "the initial state and every step");
    assert_eq!(rows[0][0], 0.0);
    assert_eq!(&rows[0][1..4], &rows[0][4..7], "the initial pose is known");
    let sq: f64 = rows
        .iter()
        .map(|r| (r[1] - r[4]).powi(2) + (r[2] - r[5]).powi(2))
        .sum();
    let rmse = (sq / rows.len() as f64).sqrt();
    assert!(
        (rmse - r["pos_rmse"].as_f64().unwrap()).abs() < 1e-9,
        "{rmse} {r}"
    );
}

#[test]
fn slam_rejects_bad_input_with_the_documented_exit_codes() {
    let o = evstream(&["slam", &bundled(), "--algo", "fs3"]);
    assert_eq!(o.status.code(), Some(2));
    let o = evstream(&["slam", &bundled(), "--algo", "fs1", "--particles", "0"]);
    assert_eq!(o.status.code(), Some(2));
    let o = evstream(&["slam", "/nonexistent/log.json", "--algo", "fs1"]);
    assert_eq!(o.status.code(), Some(3));
    let bad = tmp("bad.json");
    let text = r#"{"dt": 0.1, "Q_filter": [1, 1], "R_filter": [1, 1], "steps": [{"ud": [1, 0], "z": [[1, 0]], "x_true": [0, 0, 0]}]}"#;
    std::fs::write(&bad, text).unwrap();
    let o = evstream(&["slam", bad.to_str().unwrap(), "--algo", "fs1"]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    let offset = text.find("[[1, 0]]").unwrap() + 1;
    assert!(
        err.contains("steps[0].z[0]") && err.contains(&format!("byte {offset}")),
        "{err}"
    );
    let o = evstream(&["slam", &bundled(), "--algo", "hinf", "--gamma", "-1"]);
    assert_eq!(o.status.code(), Some(2));
}
