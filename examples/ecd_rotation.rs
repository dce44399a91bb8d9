//! Real-data check on the bundled Event Camera Dataset slices: the camera rotation over each
//! slice estimated **from the events** by contrast maximisation (`estimate::cmax`, Gallego &
//! Scaramuzza 2017) and from feature tracks (`estimate::rotation`, Kabsch on the bearings of
//! each track at its first and last update) against the IMU's mean angular velocity over the slice
//! (`motion.txt` × duration) and, for `shapes_rotation`, the motion-capture ground truth
//! (`mocap_2.0-2.3s.txt`, the 2.0–2.3 s lines of the MIT-licensed ground truth, see
//! `data/README.md`).
//! Rotation angles are compared (the angle of a relative rotation does not depend on the
//! camera–marker hand-eye rotation, which the dataset does not give).
//!
//! ```text
//! cargo run --release --example ecd_rotation [-- --tracks-dir DIR] [--ideal-lens]
//! ```
//!
//! Tracks come from `<slice>/tracks.txt` or `DIR/<slice>.txt` (`t[s] id x y`, pixels) when such
//! files exist, and otherwise from the slice's own events through FA-Harris and the feature
//! tracker (`estimate::events::tracks_from_events`, default parameters). Only tracks spanning
//! at least half the slice enter the rotation estimate.
//!
//! The contrast-maximisation estimate is compared with `motion.txt` as a vector (angle between
//! the two rates and relative magnitude error): the DAVIS's IMU and the camera share their
//! axes up to the small IMU–camera rotation the dataset's calibration gives, so the vectors
//! are comparable to about a degree. `--ideal-lens` ignores the lens distortion (a diagnostic:
//! the contrast is lower on every slice without it, so the distortion model is right).

use std::path::PathBuf;

use evstream::estimate::camera::PinholeCamera;
use evstream::estimate::cmax::{CmaxParams, angular_velocity};
use evstream::estimate::events::tracks_from_events;
use evstream::estimate::rotation::rotation_from_bearings;
use evstream::estimate::track::TrackUpdate;
use evstream::event::SensorSize;
use evstream::io::ecd::{Calibration, EcdReader, GroundTruthReader};
use evstream::io::tracks::TrackReader;
use evstream::metrics::trajectory3d::{interpolate, orientation_error};
use nalgebra::Vector3;

const SLICES: [&str; 4] = [
    "shapes_rotation",
    "boxes_rotation",
    "dynamic_rotation",
    "poster_rotation",
];

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let tracks_dir = args
        .iter()
        .position(|a| a == "--tracks-dir")
        .and_then(|i| args.get(i + 1))
        .map(PathBuf::from);
    // Diagnostic: ignore the lens distortion of calib.txt.
    let ideal_lens = args.iter().any(|a| a == "--ideal-lens");
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/ecd");
    for name in SLICES {
        let dir = root.join(name);
        let calib =
            Calibration::parse(&std::fs::read_to_string(dir.join("calib.txt")).unwrap()).unwrap();
        let cam = PinholeCamera {
            fx: calib.fx,
            fy: calib.fy,
            cx: calib.cx,
            cy: calib.cy,
            distortion: if ideal_lens {
                [0.0; 5]
            } else {
                calib.distortion
            },
            width: 240,
            height: 180,
        };
        let events: Vec<_> = EcdReader::open(dir.join("events.txt"))
            .unwrap()
            .flat_map(Result::unwrap)
            .collect();
        let (t0, t1) = (events[0].t, events[events.len() - 1].t);
        let dur = (t1 - t0).as_secs_f64();
        let motion = std::fs::read_to_string(dir.join("motion.txt")).unwrap();
        let w: Vec<f64> = motion
            .split_whitespace()
            .map(|v| v.parse().unwrap())
            .collect();
        let imu_angle = Vector3::new(w[0], w[1], w[2]).norm() * dur;
        let gt_angle = dir.join("mocap_2.0-2.3s.txt").is_file().then(|| {
            let gt: Vec<_> = GroundTruthReader::open(dir.join("mocap_2.0-2.3s.txt"))
                .unwrap()
                .flat_map(Result::unwrap)
                .collect();
            let (a, b) = (interpolate(&gt, t0).unwrap(), interpolate(&gt, t1).unwrap());
            orientation_error(&b.orientation, &a.orientation)
        });
        let track_file = [
            Some(dir.join("tracks.txt")),
            tracks_dir.as_ref().map(|d| d.join(format!("{name}.txt"))),
        ]
        .into_iter()
        .flatten()
        .find(|p| p.is_file());
        let reference = format!(
            "IMU mean rate × {:.1} ms = {:.3}°{}",
            dur * 1e3,
            imu_angle.to_degrees(),
            gt_angle.map_or(String::new(), |g| format!(
                ", ground truth {:.3}°",
                g.to_degrees()
            ))
        );
        let imu_w = Vector3::new(w[0], w[1], w[2]);
        match angular_velocity(&events, &cam, &CmaxParams::default()).unwrap() {
            Some(est) => {
                let angle_between = libm_acos(est.omega.normalize().dot(&imu_w.normalize()));
                println!(
                    "{name}: events -> ω = ({:+.3}, {:+.3}, {:+.3}) rad/s, rotation {:.3}° \
                     (contrast gain {:.2}, {} evaluations); IMU ω = ({:+.3}, {:+.3}, {:+.3}): \
                     direction off by {:.1}°, |ω| off by {:+.1} %; {reference}",
                    est.omega.x,
                    est.omega.y,
                    est.omega.z,
                    est.rotation().angle().to_degrees(),
                    est.contrast_gain(),
                    est.evaluations,
                    imu_w.x,
                    imu_w.y,
                    imu_w.z,
                    angle_between.to_degrees(),
                    (est.omega.norm() / imu_w.norm() - 1.0) * 100.0,
                );
            }
            None => println!("{name}: FAILED — too few events for contrast maximisation"),
        }
        let (tracks, source): (Vec<TrackUpdate>, String) = match track_file {
            Some(file) => (
                TrackReader::open(&file)
                    .unwrap()
                    .flat_map(Result::unwrap)
                    .collect(),
                file.display().to_string(),
            ),
            None => (
                tracks_from_events(&events, SensorSize::DAVIS240, &Default::default()).unwrap(),
                "fa_harris -> tracker on the slice's events".to_string(),
            ),
        };
        let mut ids: Vec<u32> = tracks.iter().map(|u| u.id).collect();
        ids.sort_unstable();
        ids.dedup();
        let bearing = |u: &TrackUpdate| {
            let (x, y) = cam.normalize(u.x, u.y);
            Vector3::new(x, y, 1.0).normalize()
        };
        let pairs: Vec<(Vector3<f64>, Vector3<f64>)> = ids
            .iter()
            .filter_map(|&id| {
                let first = tracks.iter().find(|u| u.id == id)?;
                let last = tracks.iter().rev().find(|u| u.id == id)?;
                ((last.t - first.t).as_secs_f64() >= 0.5 * dur)
                    .then(|| (bearing(first), bearing(last)))
            })
            .collect();
        let mut scratch = vec![0.0; pairs.len()];
        match rotation_from_bearings(&pairs, &mut scratch) {
            Some(r) => println!(
                "{name}: {} tracks ({} updates, from {source}), {} spanning half the slice -> \
                 rotation {:.3}°; {reference}",
                ids.len(),
                tracks.len(),
                pairs.len(),
                r.angle().to_degrees()
            ),
            None => println!(
                "{name}: FAILED — of {} tracks ({} updates, from {source}) only {} span half \
                 the slice; {reference}",
                ids.len(),
                tracks.len(),
                pairs.len()
            ),
        }
    }
}

fn libm_acos(c: f64) -> f64 {
    c.clamp(-1.0, 1.0).acos()
}
