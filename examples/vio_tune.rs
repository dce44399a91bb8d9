//! Parameter sweeps on the tuning flights (seeds 1001…), parameters from environment variables
//! so that one build serves a whole sweep (`N`, `SP`, `SA`, `SV`, `SBG`, `SBA`, `LMAX`, `LMIN`,
//! `INFL`, `H`, `GLOBAL`, `MATURE`, `FREEZE`, `ANCHOR`, `MAPSIG`, `EPIX`, `KNOWN`, `SEEDS`,
//! `DUR`, `VERBOSE`). The evaluation flights (seeds 1–10) are never used here.
//!
//! ```text
//! H=0.75 KNOWN=1 SEEDS=5 DUR=20 cargo run --release --example vio_tune -- pf
//! ```
use evstream::estimate::ekf::{EkfParams, ekf_stage};
use evstream::estimate::pf::{PfParams, pf_stage};
use evstream::estimate::track::merge_inputs;
use evstream::estimate::vio::{PoseEstimate, VioParams};
use evstream::event::{Pose, TimeDelta};
use evstream::metrics::trajectory3d as m;
use evstream::sim::flight::{Flight, FlightConfig};
use evstream::stage::Stage;

fn env(name: &str, default: f64) -> f64 {
    std::env::var(name)
        .ok()
        .map_or(default, |v| v.parse().unwrap())
}

fn main() {
    let which = std::env::args().nth(1).unwrap_or("ekf".into());
    let dur = env("DUR", 20.0) as i64;
    let verbose = env("VERBOSE", 0.0) > 0.0;
    let mut vio = VioParams::default();
    vio.map.mature_relative_sigma = env("MATURE", vio.map.mature_relative_sigma);
    vio.map.freeze_mature = env("FREEZE", f64::from(u8::from(vio.map.freeze_mature))) > 0.0;
    vio.map.anchor_sigma = env("ANCHOR", vio.map.anchor_sigma);
    vio.map.observation_sigma_px = env("MAPSIG", vio.map.observation_sigma_px);
    let mut pf = PfParams::default();
    pf.particles = env("N", 64.0) as usize;
    pf.sigma_position = env("SP", pf.sigma_position);
    pf.sigma_attitude = env("SA", pf.sigma_attitude.to_degrees()).to_radians();
    pf.sigma_velocity = env("SV", pf.sigma_velocity);
    pf.sigma_gyro_bias = env("SBG", pf.sigma_gyro_bias);
    pf.sigma_accel_bias = env("SBA", pf.sigma_accel_bias);
    pf.proposal.lambda_max = env("LMAX", pf.proposal.lambda_max);
    pf.proposal.lambda_min = env("LMIN", pf.proposal.lambda_min);
    pf.proposal.inflation = env("INFL", pf.proposal.inflation);
    pf.kde.bandwidth_px = env("H", pf.kde.bandwidth_px);
    if env("GLOBAL", 0.0) > 0.0 {
        pf.proposal.feature_term = evstream::estimate::pf::proposal::FeatureTerm::Global;
    }
    pf.kde.min_bandwidth_px = pf.kde.min_bandwidth_px.min(pf.kde.bandwidth_px);
    pf.kde.landmark_uncertainty = env("WIDEN", 1.0) > 0.0;
    let mut ekf = EkfParams::default();
    ekf.pixel_sigma = env("EPIX", ekf.pixel_sigma);
    let mut total = 0.0;
    let seeds: Vec<u64> = (1001..=(1000 + env("SEEDS", 5.0) as u64)).collect();
    for &seed in &seeds {
        let flight = Flight::generate(&FlightConfig {
            duration: TimeDelta::from_secs(dur),
            ..FlightConfig::new(seed)
        });
        let inputs = merge_inputs(&flight.imu, &flight.tracks);
        let cam = flight.config.camera;
        let mut out: Vec<PoseEstimate> = Vec::new();
        let stats = if which == "ekf" {
            let mut s = ekf_stage(ekf, vio, cam, flight.initial_state(), flight.imu[0].t).unwrap();
            if env("KNOWN", 0.0) > 0.0 {
                for l in &flight.warehouse.landmarks {
                    s.map_mut().insert_known(l.position, 0.002);
                }
            }
            s.process(&inputs, &mut out);
            format!("{:?} {:?}", s.map().stats(), s.filter().stats())
        } else {
            let mut s = pf_stage(
                PfParams { seed, ..pf },
                vio,
                cam,
                flight.initial_state(),
                flight.imu[0].t,
            )
            .unwrap();
            if env("KNOWN", 0.0) > 0.0 {
                for l in &flight.warehouse.landmarks {
                    s.map_mut().insert_known(l.position, 0.002);
                }
            }
            s.process(&inputs, &mut out);
            let st = s.filter().stats();
            format!(
                "{:?} resamples {} mean λ {:.2} neff {:.1}",
                s.map().stats(),
                st.resamples,
                st.lambda_sum / st.updates.max(1) as f64,
                st.last_neff
            )
        };
        let pairs: Vec<(Pose, Pose)> = out
            .iter()
            .map(|e| (e.pose(), flight.pose_at(e.t)))
            .collect();
        let rmse = m::position_rmse(&pairs) * 100.0;
        total += rmse;
        if verbose {
            for e in out.iter().step_by(100) {
                let g = flight.pose_at(e.t);
                let err = e.state.p - g.position;
                println!(
                    "  t {:.2} err {:.3} {:.3} {:.3} sd {:.3} obs {} bg_err {:.4} rot {:.3}",
                    e.t.as_secs_f64(),
                    err.x,
                    err.y,
                    err.z,
                    e.covariance.fixed_view::<3, 3>(0, 0).trace().sqrt(),
                    e.observations,
                    (e.state.bg - flight.state_at(e.t).bg).norm(),
                    m::orientation_error(&e.state.q, &g.orientation).to_degrees()
                );
            }
        }
        println!(
            "seed {seed} rmse {rmse:.2} cm rot {:.2}° {stats}",
            m::orientation_rmse_deg(&pairs)
        );
    }
    println!("MEAN {:.2} cm", total / seeds.len() as f64);
}
