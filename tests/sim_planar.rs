//! Planar SLAM logs and scenarios: the JSON format (the shared PythonRobotics layout and
//! evstream's own), typed errors, and the generated scenarios' statistics.

use evstream::estimate::fastslam::MotionModel;
use evstream::estimate::fastslam::model::{predict_observation, wrap_angle};
use evstream::sim::planar::{LogError, PlanarLog, Scenario, replay};

/// Three steps in the layout of `../shared/data/planar_slam/*.json` (values made up).
const SHARED_LAYOUT: &str = r#"{"seed": 0, "landmarks": [[10.0, -2.0], [15.0, 10.0]], "dt": 0.1,
 "sim_time": 0.3, "max_range": 20.0, "Q_sim": [0.09, 0.0012184696791468343],
 "R_sim": [0.25, 0.030461741978670857], "yaw_rate_offset": 0.01,
 "Q_filter": [9.0, 0.030461741978670857], "R_filter": [1.0, 0.12184696791468343],
 "note": "variances (diag); z=[range,bearing,lm_id]; ud=[v,yawrate] noisy input given to filter",
 "steps": [
  {"t": 0.1, "u": [0.0, 0.0], "ud": [0.07, 0.26], "z": [[10.7, -0.18, 0], [18.3, 0.66, 1]],
   "x_true": [0.0, 0.0, 0.0], "x_dr": [0.007, 0.0, 0.026]},
  {"t": 0.2, "u": [1.0, 0.1], "ud": [0.43, -0.11], "z": [], "x_true": [0.1, 0.0, 0.01],
   "x_dr": [0.05, 0.001, 0.014]},
  {"t": 0.30000000000000004, "u": [1.0, 0.1], "ud": [-0.17, 0.03], "z": [[10.8, -0.24, 0]],
   "x_true": [0.19999500004166654, 0.000999983333416645, 0.02], "x_dr": [0.03, 0.0008, 0.018]}
 ]}"#;

#[test]
fn reads_the_shared_layout() {
    let log = PlanarLog::from_json(SHARED_LAYOUT.as_bytes()).unwrap();
    assert_eq!(log.dt, 0.1);
    assert_eq!(log.motion, MotionModel::Unicycle);
    assert_eq!(log.initial_pose, nalgebra::Vector3::zeros());
    assert_eq!(log.landmarks.len(), 2);
    assert_eq!(log.obs_cov[(0, 0)], 9.0);
    assert_eq!(log.obs_cov[(1, 1)], 0.030461741978670857);
    assert_eq!(log.control_cov[(0, 0)], 1.0);
    assert_eq!(log.sim_obs_cov.unwrap()[(0, 0)], 0.09);
    assert_eq!(log.max_range, Some(20.0));
    assert_eq!(log.seed, Some(0));
    assert_eq!(log.steps.len(), 3);
    assert_eq!(log.steps[2].t, 0.30000000000000004);
    assert_eq!(log.steps[0].z.len(), 2);
    assert_eq!(log.steps[0].z[1].id, 1);
    assert!(log.steps[1].z.is_empty());
    assert_eq!(log.steps[2].x_true[0], 0.19999500004166654);
    assert_eq!(log.truth().len(), 4);
    assert_eq!(log.dead_reckoning().unwrap()[3][0], 0.03);
    let run = replay(
        &log,
        log.filter_params(evstream::estimate::fastslam::Algorithm::FastSlam1, 5),
        1,
    )
    .unwrap();
    assert_eq!(run.estimates.len(), 4);
}

#[test]
fn generated_logs_round_trip_through_json_exactly() {
    for scenario in [
        Scenario {
            path_length: 3.0,
            ..Scenario::paper_50x50()
        },
        Scenario {
            path_length: 3.0,
            ..Scenario::table3_30x60().with_consistency_noise()
        },
    ] {
        let log = scenario.generate(9).unwrap();
        let text = log.to_json();
        let back = PlanarLog::from_json(text.as_bytes()).unwrap();
        assert_eq!(back, log);
        assert_eq!(back.to_json(), text);
    }
    // And the shared layout survives evstream's writer.
    let shared = PlanarLog::from_json(SHARED_LAYOUT.as_bytes()).unwrap();
    assert_eq!(
        PlanarLog::from_json(shared.to_json().as_bytes()).unwrap(),
        shared
    );
}

fn field_error(text: &str) -> (String, usize, &'static str) {
    match PlanarLog::from_json(text.as_bytes()) {
        Err(LogError::Field {
            path,
            offset,
            expected,
        }) => (path, offset, expected),
        other => panic!("{other:?}"),
    }
}

#[test]
fn bad_logs_name_the_field_and_the_byte() {
    let base = r#"{"dt": 0.1, "Q_filter": [1, 1], "R_filter": [1, 1], "steps": [STEP]}"#;
    let with = |step: &str| base.replace("STEP", step);
    let good = r#"{"ud": [1, 0], "z": [[1, 0, 2]], "x_true": [0, 0, 0]}"#;
    assert!(PlanarLog::from_json(with(good).as_bytes()).is_ok());

    let text = with(r#"{"ud": [1, 0], "z": [[1, 0]], "x_true": [0, 0, 0]}"#);
    let (path, offset, expected) = field_error(&text);
    assert_eq!(path, "steps[0].z[0]");
    assert_eq!(&text[offset..offset + 6], "[1, 0]");
    assert_eq!(expected, "an array of 3 numbers");

    let text = with(r#"{"ud": [1, 0], "z": [[1, 0, 2.5]], "x_true": [0, 0, 0]}"#);
    assert_eq!(field_error(&text).0, "steps[0].z[0]");
    let text = with(r#"{"ud": [1, 0], "z": [[-1, 0, 2]], "x_true": [0, 0, 0]}"#);
    assert_eq!(field_error(&text).2, "a non-negative range");
    let text = with(r#"{"z": [], "x_true": [0, 0, 0]}"#);
    assert_eq!(field_error(&text).0, "steps[0].ud");
    let text = with(r#"{"ud": [1, "x"], "z": [], "x_true": [0, 0, 0]}"#);
    let (path, offset, _) = field_error(&text);
    assert_eq!(
        (path.as_str(), &text[offset..offset + 3]),
        ("steps[0].ud", "\"x\"")
    );
    let text = base.replace("0.1", "-1").replace("STEP", good);
    assert_eq!(field_error(&text).2, "a positive number");
    let text = base
        .replace("[1, 1], \"R", "[1, 0], \"R")
        .replace("STEP", good);
    assert_eq!(field_error(&text).0, "Q_filter");
    let text = base
        .replace(r#""dt": 0.1,"#, r#""dt": 0.1, "motion_model": "bicycle","#)
        .replace("STEP", good);
    assert_eq!(field_error(&text).0, "wheelbase");
    assert_eq!(field_error("[1, 2]").0, "(document)");

    match PlanarLog::from_json(b"{\"dt\": 0.1, \"steps\": [1, 2") {
        Err(LogError::Syntax(e)) => assert_eq!(e.offset, 26),
        other => panic!("{other:?}"),
    }
    let e = PlanarLog::from_json(b"{\"dt\": 0.1}").unwrap_err();
    assert_eq!(e.to_string(), "Q_filter (byte 0): expected this key");
}

#[test]
fn scenarios_follow_the_papers_settings() {
    let s = Scenario::paper_50x50();
    assert_eq!((s.width, s.height, s.landmarks), (50.0, 50.0, 60));
    assert_eq!(
        (s.speed, s.wheelbase, s.sigma_v, s.sigma_range),
        (0.5, 0.8, 0.05, 0.08)
    );
    assert!((s.sigma_steer.to_degrees() - 2.0).abs() < 1e-12);
    assert!((s.sigma_bearing.to_degrees() - 4.0).abs() < 1e-12);
    assert!((s.max_steer_rate.to_degrees() - 30.0).abs() < 1e-12);
    assert_eq!((s.dt, s.observe_every), (0.02, 5));
    let t = Scenario::paper_100x100();
    assert_eq!((t.width, t.height, t.landmarks), (100.0, 100.0, 60));
    let t3 = Scenario::table3_30x60();
    assert_eq!((t3.width, t3.height, t3.path_length), (30.0, 60.0, 300.0));
    assert_eq!(Scenario::table3_100x100().path_length, 500.0);
    let c = s.with_consistency_noise();
    assert_eq!((c.sigma_v, c.sigma_range), (0.1, 0.05));
    assert!((c.sigma_steer.to_degrees() - 3.0).abs() < 1e-12);
    assert!((c.sigma_bearing.to_degrees() - 1.0).abs() < 1e-12);
    let mut bad = s;
    bad.dt = 0.0;
    assert!(bad.generate(1).is_err());
    bad = s;
    bad.inset = 30.0;
    assert!(bad.validate().is_err());
}

#[test]
fn generated_data_have_the_stated_geometry_and_noise() {
    let scenario = Scenario {
        path_length: 60.0,
        ..Scenario::paper_50x50()
    };
    let log = scenario.generate(4).unwrap();
    let model = log.motion;
    assert_eq!(model, MotionModel::Bicycle { wheelbase: 0.8 });
    assert_eq!(log.landmarks.len(), 60);
    assert!(
        log.landmarks
            .iter()
            .all(|m| (0.0..=50.0).contains(&m[0]) && (0.0..=50.0).contains(&m[1]))
    );
    assert_eq!(log.steps.len(), 6000);
    let (mut prev, mut prev_steer) = (log.initial_pose, 0.0);
    let (mut dr, mut db, mut n) = (Vec::new(), Vec::new(), 0usize);
    let (mut dv, mut dg) = (Vec::new(), Vec::new());
    for (k, step) in log.steps.iter().enumerate() {
        let u = step.u.unwrap();
        // The truth follows the model under the true control, within the steering limits.
        let want = model.predict(&prev, &u, log.dt);
        assert!((want - step.x_true).norm() < 1e-12);
        assert!(u[1].abs() <= scenario.max_steer + 1e-12);
        assert!((u[1] - prev_steer).abs() <= scenario.max_steer_rate * log.dt + 1e-12);
        prev = step.x_true;
        prev_steer = u[1];
        dv.push(step.ud[0] - u[0]);
        dg.push(step.ud[1] - u[1]);
        assert_eq!(step.z.is_empty(), (k + 1) % 5 != 0, "observations at 10 Hz");
        for o in &step.z {
            let p = predict_observation(&step.x_true, &log.landmarks[o.id as usize]).unwrap();
            assert!(p.z[0] <= scenario.max_range && p.z[1].abs() <= std::f64::consts::FRAC_PI_2);
            dr.push(o.range - p.z[0]);
            db.push(wrap_angle(o.bearing - p.z[1]));
        }
        n += step.z.len();
    }
    // Every landmark in range and view is reported, and only those.
    let in_view: usize = log
        .steps
        .iter()
        .filter(|s| !s.z.is_empty())
        .map(|s| {
            log.landmarks
                .iter()
                .filter(|m| {
                    let p = predict_observation(&s.x_true, m).unwrap();
                    p.z[0] <= scenario.max_range && p.z[1].abs() <= std::f64::consts::FRAC_PI_2
                })
                .count()
        })
        .sum();
    assert_eq!(n, in_view);
    let sd = |v: &[f64]| {
        let m = v.iter().sum::<f64>() / v.len() as f64;
        (
            (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / v.len() as f64).sqrt(),
            m,
        )
    };
    for (v, sigma, what) in [
        (&dr, scenario.sigma_range, "range"),
        (&db, scenario.sigma_bearing, "bearing"),
        (&dv, scenario.sigma_v, "speed"),
        (&dg, scenario.sigma_steer, "steering"),
    ] {
        let (s, m) = sd(v);
        assert!((s / sigma - 1.0).abs() < 0.05, "{what}: sd {s} vs {sigma}");
        assert!(
            m.abs() < 5.0 * sigma / (v.len() as f64).sqrt(),
            "{what}: mean {m}"
        );
    }
    // Same map, other noise.
    let again = scenario.generate_with(log.landmarks.clone(), 5).unwrap();
    assert_eq!(again.landmarks, log.landmarks);
    assert_eq!(again.steps.len(), log.steps.len());
    assert_ne!(again.steps[10].ud, log.steps[10].ud);
    assert_eq!(
        again.steps[10].x_true, log.steps[10].x_true,
        "the true path does not depend on noise"
    );
}

#[test]
fn the_robot_drives_the_waypoint_loop() {
    let scenario = Scenario {
        path_length: 130.0,
        ..Scenario::paper_50x50()
    };
    let log = scenario.generate(1).unwrap();
    // It visits every corner of the 30 × 30 m loop and comes back near the start.
    for corner in scenario.waypoints() {
        let closest = log
            .steps
            .iter()
            .map(|s| (s.x_true.xy() - corner).norm())
            .fold(f64::INFINITY, f64::min);
        assert!(closest < 3.0, "corner {corner}: {closest}");
    }
    let end = log.steps.last().unwrap().x_true.xy();
    assert!((end - scenario.waypoints()[0]).norm() < 12.0, "{end}");
}
