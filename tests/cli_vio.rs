//! `evstream sim flight`, `evstream run DIR --pipeline vio --trajectory FILE` and
//! `evstream render trajectory`, end to end (interfaces used by scripts outside the project).

mod common;

use std::path::PathBuf;

use common::{evstream, stderr};
use evstream::event::Pose;
use evstream::io::ecd::{EcdReader, GroundTruthReader, ImuReader};
use evstream::metrics::trajectory3d as metrics;

fn tmp(name: &str) -> PathBuf {
    common::tmp_dir("cli-vio").join(name)
}

fn poses(path: &std::path::Path) -> Vec<Pose> {
    GroundTruthReader::open(path)
        .unwrap()
        .flat_map(Result::unwrap)
        .collect()
}

#[test]
fn a_simulated_flight_runs_through_vio_and_renders() {
    let dir = tmp("flight");
    let d = dir.to_str().unwrap();
    let o = evstream(&[
        "sim",
        "flight",
        "--seed",
        "5",
        "--out",
        d,
        "--duration-s",
        "0.3",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    for f in [
        "events.txt",
        "imu.txt",
        "calib.txt",
        "groundtruth.txt",
        "tracks.txt",
    ] {
        assert!(dir.join(f).is_file(), "{f}");
    }
    let events: Vec<_> = EcdReader::open(dir.join("events.txt"))
        .unwrap()
        .flat_map(Result::unwrap)
        .collect();
    assert!(events.len() > 10_000, "{} events", events.len());
    assert!(events.iter().all(|e| e.x < 240 && e.y < 180));
    let imu: Vec<_> = ImuReader::open(dir.join("imu.txt"))
        .unwrap()
        .flat_map(Result::unwrap)
        .collect();
    assert_eq!(imu.len(), 61);
    let gt = poses(&dir.join("groundtruth.txt"));
    for (estimator, limit) in [("pf", 0.05), ("ekf", 0.05), ("imu", 1.0)] {
        let traj = tmp(&format!("{estimator}.txt"));
        let spec = format!("vio(estimator={estimator}, particles=32, seed=3)");
        let o = evstream(&[
            "run",
            d,
            "--pipeline",
            &spec,
            "--trajectory",
            traj.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        assert!(stderr(&o).contains("position RMSE"), "{}", stderr(&o));
        // TUM: `t x y z qx qy qz qw`, t in seconds.
        let text = std::fs::read_to_string(&traj).unwrap();
        let first = text.lines().next().unwrap();
        assert_eq!(first.split_whitespace().count(), 8, "{first}");
        let est = poses(&traj);
        assert!(est.len() > 20);
        let pairs = metrics::associate(&est, &gt);
        let rmse = metrics::position_rmse(&pairs);
        assert!(rmse < limit, "{estimator}: {rmse} m");
    }
    let png = tmp("plot.png");
    let o = evstream(&[
        "render",
        "trajectory",
        "--estimate",
        tmp("pf.txt").to_str().unwrap(),
        "--groundtruth",
        dir.join("groundtruth.txt").to_str().unwrap(),
        "--out",
        png.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    assert!(bytes.len() > 1200 * 600 * 3);
}

#[test]
fn vio_makes_tracks_from_events_with_tracks_events() {
    let dir = tmp("from_events");
    let d = dir.to_str().unwrap();
    let o = evstream(&[
        "sim",
        "flight",
        "--seed",
        "8",
        "--out",
        d,
        "--duration-s",
        "0.3",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    // tracks.txt is not read: the chain runs on events.txt alone.
    std::fs::remove_file(dir.join("tracks.txt")).unwrap();
    let traj = tmp("events_ekf.txt");
    let o = evstream(&[
        "run",
        d,
        "--pipeline",
        "vio(estimator=ekf, tracks=events, tracker_n=150)",
        "--trajectory",
        traj.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("events -> fa_harris -> tracker ->"),
        "{}",
        stderr(&o)
    );
    assert!(poses(&traj).len() >= 28, "a pose every 10 ms over 0.3 s");
    // Front-end parameters without tracks=events are a usage error.
    let o = evstream(&[
        "run",
        d,
        "--pipeline",
        "vio(tracker_n=150)",
        "--trajectory",
        traj.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("tracks=events"), "{}", stderr(&o));
}

#[test]
fn vio_without_tracks_names_what_is_missing() {
    let dir = tmp("no_tracks");
    let d = dir.to_str().unwrap();
    let o = evstream(&[
        "sim",
        "flight",
        "--seed",
        "6",
        "--out",
        d,
        "--duration-s",
        "0.1",
        "--no-events",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    std::fs::remove_file(dir.join("tracks.txt")).unwrap();
    let traj = tmp("none.txt");
    let o = evstream(&[
        "run",
        d,
        "--pipeline",
        "vio",
        "--trajectory",
        traj.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("features::tracker"), "{}", stderr(&o));
    // The IMU-only estimator needs no tracks.
    let o = evstream(&[
        "run",
        d,
        "--pipeline",
        "vio(estimator=imu)",
        "--trajectory",
        traj.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(poses(&traj).len() >= 5, "a pose every 10 ms over 0.1 s");
    // The bundled real slices have no IMU: said first.
    let slice = format!("{}/data/ecd/shapes_rotation", env!("CARGO_MANIFEST_DIR"));
    let o = evstream(&[
        "run",
        &slice,
        "--pipeline",
        "vio",
        "--trajectory",
        traj.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("imu.txt"), "{}", stderr(&o));
    let o = evstream(&[
        "run",
        d,
        "--pipeline",
        "vio(bogus=1)",
        "--trajectory",
        traj.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let o = evstream(&["run", d, "--pipeline", "vio"]);
    assert!(stderr(&o).contains("--trajectory"), "{}", stderr(&o));
}
