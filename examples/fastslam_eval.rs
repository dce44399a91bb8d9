//! Evaluation of the FastSLAM family (`fs1`, `fs2`, `hinf`, `pso-hinf`) against paper 003's
//! claims. Heavy (minutes on 2 cores); CI only builds it.
//!
//! ```text
//! cargo run --release --example fastslam_eval -- [EXPERIMENT…] [--seeds N] [--threads T] [--out DIR]
//! ```
//!
//! Experiments (default: all of them):
//!
//! - `particles` — position RMSE against particle count in paper 003's 50 × 50 m and
//!   100 × 100 m worlds (Tables 1–2), mean over `--seeds` scenarios (default 20).
//! - `shared` — the shared PythonRobotics logs (`../shared/data/planar_slam/`, or
//!   `$EVSTREAM_SHARED_DATA/planar_slam/`; skipped with a message when absent), mean and range over `--seeds` filter seeds.
//! - `nees` — consistency over 50 Monte-Carlo runs with the 95% bounds (paper 003 Fig. 3);
//!   the per-step mean NEES is written to `DIR/nees_*.csv`.
//! - `table3` — particles needed to match FastSLAM 2.0's accuracy (paper 003 Table 3).
//! - `gamma` — the H∞ attenuation level `γ`: RMSE, NEES and fallbacks against `γ`.
//! - `hard` — not a paper setting: the 50 × 50 m world with a 15 m sensor range and 4× / 3× the
//!   control noise, where the particle count matters; RMSE against particle count and the
//!   particles needed to match FastSLAM 2.0 with 35.
//!
//! Every run of scenario seed `s` uses filter seed `s`; all algorithms see the same logs.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use evstream::estimate::fastslam::{Algorithm, LandmarkUpdate};
use evstream::metrics::trajectory::NeesBounds;
use evstream::sim::planar::{PlanarLog, Scenario, replay};

/// Maps `f` over `items` on `threads` threads, keeping the order.
fn par_map<T: Sync, R: Send>(items: &[T], threads: usize, f: impl Fn(&T) -> R + Sync) -> Vec<R> {
    let next = AtomicUsize::new(0);
    let mut out: Vec<(usize, R)> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads.max(1))
            .map(|_| {
                s.spawn(|| {
                    let mut mine = Vec::new();
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        if i >= items.len() {
                            break mine;
                        }
                        mine.push((i, f(&items[i])));
                    }
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().unwrap())
            .collect()
    });
    out.sort_by_key(|(i, _)| *i);
    out.into_iter().map(|(_, r)| r).collect()
}

#[derive(Clone, Debug)]
struct Outcome {
    rmse: f64,
    yaw_rmse_deg: f64,
    /// NEES per state; +∞ where the covariance is singular (a collapsed particle set claims
    /// certainty it does not have), NaN at the known initial state.
    nees: Vec<f64>,
    hinf_updates: u64,
    hinf_fallbacks: u64,
    pso_iterations: u64,
    updates: u64,
}

fn run(log: &PlanarLog, algo: Algorithm, n: usize, seed: u64, gamma: Option<f64>) -> Outcome {
    let mut params = log.filter_params(algo, n);
    if let (Some(g), LandmarkUpdate::HInf(h)) = (gamma, &mut params.landmark_update) {
        h.gamma = g;
    }
    let r = replay(log, params, seed).expect("valid parameters");
    let s = *r.stats();
    Outcome {
        rmse: r.position_rmse(log),
        yaw_rmse_deg: r.yaw_rmse(log).to_degrees(),
        nees: r
            .nees(log)
            .into_iter()
            .enumerate()
            .map(|(k, v)| match (k, v) {
                (0, _) => f64::NAN,
                (_, Some(v)) => v,
                (_, None) => f64::INFINITY,
            })
            .collect(),
        hinf_updates: s.hinf_updates,
        hinf_fallbacks: s.hinf_fallbacks,
        pso_iterations: s.pso_iterations,
        updates: s.updates,
    }
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

/// Standard error of the mean.
fn sem(v: &[f64]) -> f64 {
    if v.len() < 2 {
        return f64::NAN;
    }
    let m = mean(v);
    let var = v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (v.len() - 1) as f64;
    (var / v.len() as f64).sqrt()
}

fn dead_reckoning_rmse(log: &PlanarLog) -> f64 {
    log.dead_reckoning_rmse()
        .expect("the log records dead reckoning")
}

struct Config {
    seeds: u64,
    threads: usize,
    out: PathBuf,
}

fn logs(scenario: &Scenario, seeds: u64, threads: usize) -> Vec<PlanarLog> {
    let s: Vec<u64> = (0..seeds).collect();
    par_map(&s, threads, |&seed| scenario.generate(seed).unwrap())
}

/// RMSE (mean ± s.e. over seeds) against particle count, per algorithm.
fn sweep(
    logs: &[PlanarLog],
    algos: &[Algorithm],
    counts: &[usize],
    threads: usize,
) -> Vec<Vec<Vec<Outcome>>> {
    let jobs: Vec<(usize, usize, usize)> = (0..algos.len())
        .flat_map(|a| (0..counts.len()).flat_map(move |c| (0..logs.len()).map(move |s| (a, c, s))))
        .collect();
    let flat = par_map(&jobs, threads, |&(a, c, s)| {
        let mut o = run(&logs[s], algos[a], counts[c], s as u64, None);
        o.nees.clear();
        o
    });
    let mut out = vec![vec![Vec::new(); counts.len()]; algos.len()];
    for (&(a, c, _), o) in jobs.iter().zip(flat) {
        out[a][c].push(o);
    }
    out
}

fn particles(cfg: &Config) -> String {
    let mut md = String::new();
    let counts = [4, 5, 10, 20, 35, 50];
    for (name, scenario) in [
        (
            "50 × 50 m, 60 landmarks, 120 m (paper 003 Table 1)",
            Scenario::paper_50x50(),
        ),
        (
            "100 × 100 m, 60 landmarks, 280 m (paper 003 Table 2)",
            Scenario::paper_100x100(),
        ),
    ] {
        let t0 = Instant::now();
        let logs = logs(&scenario, cfg.seeds, cfg.threads);
        let dr: Vec<f64> = logs.iter().map(dead_reckoning_rmse).collect();
        let res = sweep(&logs, &Algorithm::ALL, &counts, cfg.threads);
        writeln!(
            md,
            "\n#### {name}\n\nPosition RMSE, m (mean ± s.e. over {} seeds; heading RMSE in \
             brackets). Dead reckoning: {:.3} ± {:.3} m.\n",
            cfg.seeds,
            mean(&dr),
            sem(&dr)
        )
        .unwrap();
        md.push_str("| particles | fs1 | fs2 | hinf | pso-hinf |\n|---|---|---|---|---|\n");
        for (c, n) in counts.iter().enumerate() {
            write!(md, "| {n} |").unwrap();
            for per_algo in &res {
                let r: Vec<f64> = per_algo[c].iter().map(|o| o.rmse).collect();
                let y: Vec<f64> = per_algo[c].iter().map(|o| o.yaw_rmse_deg).collect();
                write!(md, " {:.3} ± {:.3} ({:.2}°) |", mean(&r), sem(&r), mean(&y)).unwrap();
            }
            md.push('\n');
        }
        eprintln!("particles/{name}: {:.0} s", t0.elapsed().as_secs_f64());
    }
    md
}

/// `../shared/data/planar_slam` beside the checkout (or beside its parent, for a git
/// worktree one level down), or `$EVSTREAM_SHARED_DATA/planar_slam`.
fn shared_dir() -> PathBuf {
    if let Some(d) = std::env::var_os("EVSTREAM_SHARED_DATA") {
        return PathBuf::from(d).join("planar_slam");
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let near = root.join("../shared/data/planar_slam");
    if near.exists() {
        return near;
    }
    root.join("../../shared/data/planar_slam")
}

fn shared(cfg: &Config) -> String {
    let dir = shared_dir();
    let mut md = String::new();
    let files: Vec<PathBuf> = (0..3)
        .map(|s| dir.join(format!("fastslam_scenario_seed{s}.json")))
        .collect();
    if !files.iter().all(|f| f.exists()) {
        let msg = format!(
            "shared: {} not found — skipping the shared-log comparison\n",
            dir.display()
        );
        eprint!("{msg}");
        return msg;
    }
    let counts = [10, 20, 50, 100];
    writeln!(
        md,
        "\n#### Shared PythonRobotics logs (500 steps, 8 landmarks)\n\nPosition RMSE, m: mean \
         [min–max] over {} filter seeds. Python FastSLAM 1.0 reference (100 particles, their \
         README): 0.3–0.9 m depending on the filter seed; dead reckoning 1–3.4 m.\n",
        cfg.seeds
    )
    .unwrap();
    md.push_str(
        "| log | DR | particles | fs1 | fs2 | hinf | pso-hinf |\n|---|---|---|---|---|---|---|\n",
    );
    for (i, f) in files.iter().enumerate() {
        let log = PlanarLog::from_json(&std::fs::read(f).unwrap()).unwrap();
        let dr = dead_reckoning_rmse(&log);
        let jobs: Vec<(usize, usize, u64)> = (0..4)
            .flat_map(|a| {
                (0..counts.len()).flat_map(move |c| (0..cfg.seeds).map(move |s| (a, c, s)))
            })
            .collect();
        let res = par_map(&jobs, cfg.threads, |&(a, c, s)| {
            run(&log, Algorithm::ALL[a], counts[c], s, None).rmse
        });
        for (c, n) in counts.iter().enumerate() {
            write!(md, "| seed{i} | {dr:.2} | {n} |").unwrap();
            for a in 0..4 {
                let r: Vec<f64> = jobs
                    .iter()
                    .zip(&res)
                    .filter(|((ja, jc, _), _)| *ja == a && *jc == c)
                    .map(|(_, &v)| v)
                    .collect();
                let (lo, hi) = r
                    .iter()
                    .fold((f64::INFINITY, 0.0f64), |(l, h), &v| (l.min(v), h.max(v)));
                write!(md, " {:.2} [{lo:.2}–{hi:.2}] |", mean(&r)).unwrap();
            }
            md.push('\n');
        }
    }
    md
}

fn nees(cfg: &Config) -> String {
    let mut md = String::new();
    let runs = 50u64;
    let bounds = NeesBounds::new(3, runs as usize, 0.95);
    std::fs::create_dir_all(&cfg.out).unwrap();
    writeln!(
        md,
        "\n#### Consistency: mean pose NEES over {runs} Monte-Carlo runs (paper 003 Fig. 3)\n\n\
         One landmark layout per world, new control and measurement noise and filter seed per \
         run; σ_v = 0.1 m/s, σ_γ = 3°, σ_r = 0.05 m, σ_θ = 1°, control 50 Hz, observations 10 Hz. \
         95% bounds of the mean NEES of a 3-DoF pose over {runs} runs: [{:.2}, {:.2}]. The \
         columns give, over the observation steps, the share of steps whose mean NEES lies \
         within / above / below the bounds, the median of the per-step mean NEES (a run whose \
         particle set has collapsed to a singular covariance counts as infinite NEES), and the \
         share of (run, step) pairs with such a collapse.\n",
        bounds.lower, bounds.upper
    )
    .unwrap();
    md.push_str("| world | particles | algorithm | within | above | below | median NEES | collapsed | RMSE, m |\n|---|---|---|---|---|---|---|---|---|\n");
    for (name, scenario, n) in [
        (
            "30 × 60 m, 300 m",
            Scenario::table3_30x60().with_consistency_noise(),
            10,
        ),
        (
            "100 × 100 m, 500 m",
            Scenario::table3_100x100().with_consistency_noise(),
            20,
        ),
    ] {
        let t0 = Instant::now();
        let landmarks = scenario.random_landmarks(0);
        let seeds: Vec<u64> = (1..=runs).collect();
        let logs = par_map(&seeds, cfg.threads, |&s| {
            scenario.generate_with(landmarks.clone(), s).unwrap()
        });
        let obs_steps: Vec<usize> = logs[0]
            .steps
            .iter()
            .enumerate()
            .filter(|(_, s)| !s.z.is_empty())
            .map(|(k, _)| k + 1)
            .collect();
        let mut csv = String::from("step,t");
        for algo in Algorithm::ALL {
            write!(csv, ",{}", algo.name()).unwrap();
        }
        csv.push('\n');
        let mut series = Vec::new();
        for algo in Algorithm::ALL {
            let jobs: Vec<usize> = (0..logs.len()).collect();
            let outs = par_map(&jobs, cfg.threads, |&i| {
                run(&logs[i], algo, n, seeds[i], None)
            });
            let mean_nees: Vec<f64> = obs_steps
                .iter()
                .map(|&k| outs.iter().map(|o| o.nees[k]).sum::<f64>() / outs.len() as f64)
                .collect();
            let within = mean_nees.iter().filter(|&&v| bounds.contains(v)).count();
            let above = mean_nees.iter().filter(|&&v| v > bounds.upper).count();
            let below = mean_nees.iter().filter(|&&v| v < bounds.lower).count();
            let mut sorted = mean_nees.clone();
            sorted.sort_by(f64::total_cmp);
            let total = mean_nees.len() as f64;
            let rmse: Vec<f64> = outs.iter().map(|o| o.rmse).collect();
            let collapsed = outs
                .iter()
                .flat_map(|o| obs_steps.iter().map(move |&k| o.nees[k]))
                .filter(|v| v.is_infinite())
                .count();
            writeln!(
                md,
                "| {name} | {n} | {} | {:.0}% | {:.0}% | {:.0}% | {:.3e} | {:.1}% | {:.3} |",
                algo.name(),
                100.0 * within as f64 / total,
                100.0 * above as f64 / total,
                100.0 * below as f64 / total,
                sorted[sorted.len() / 2],
                100.0 * collapsed as f64 / (total * outs.len() as f64),
                mean(&rmse)
            )
            .unwrap();
            series.push(mean_nees);
        }
        for (j, &k) in obs_steps.iter().enumerate() {
            write!(csv, "{k},{:.2}", logs[0].steps[k - 1].t).unwrap();
            for s in &series {
                write!(csv, ",{:.6}", s[j]).unwrap();
            }
            csv.push('\n');
        }
        let file = cfg.out.join(format!(
            "nees_{}.csv",
            name.split(',')
                .next()
                .unwrap()
                .replace(" × ", "x")
                .replace(" m", "m")
        ));
        std::fs::write(&file, csv).unwrap();
        eprintln!(
            "nees/{name}: {:.0} s, series in {}",
            t0.elapsed().as_secs_f64(),
            file.display()
        );
    }
    md
}

/// Mean RMSE against particle count for every algorithm, and the smallest count at which each
/// matches FastSLAM 2.0 with `paper_n` particles.
fn needed(
    cfg: &Config,
    md: &mut String,
    name: &str,
    scenario: &Scenario,
    paper_n: usize,
    claim: &str,
) {
    let counts = [2, 3, 4, 5, 7, 10, 15, 20, 25, 35, 50];
    let t0 = Instant::now();
    let logs = logs(scenario, cfg.seeds, cfg.threads);
    let dr: Vec<f64> = logs.iter().map(dead_reckoning_rmse).collect();
    let res = sweep(&logs, &Algorithm::ALL, &counts, cfg.threads);
    let rmse = |a: usize, c: usize| -> Vec<f64> { res[a][c].iter().map(|o| o.rmse).collect() };
    let fs2 = 1;
    let target = mean(&rmse(
        fs2,
        counts.iter().position(|&n| n == paper_n).unwrap(),
    ));
    writeln!(
        md,
        "\n{name} (paper: {claim}). Dead reckoning {:.3} ± {:.3} m. Target: fs2 with {paper_n} \
         particles, {target:.3} m.\n",
        mean(&dr),
        sem(&dr)
    )
    .unwrap();
    md.push_str("| particles |");
    for a in Algorithm::ALL {
        write!(md, " {} |", a.name()).unwrap();
    }
    md.push_str("\n|---|---|---|---|---|\n");
    for (c, n) in counts.iter().enumerate() {
        write!(md, "| {n} |").unwrap();
        for a in 0..4 {
            let r = rmse(a, c);
            write!(md, " {:.3} ± {:.3} |", mean(&r), sem(&r)).unwrap();
        }
        md.push('\n');
    }
    md.push_str("| **needed** |");
    for a in 0..4 {
        match (0..counts.len()).find(|&c| mean(&rmse(a, c)) <= target) {
            Some(c) => write!(md, " **{}** |", counts[c]).unwrap(),
            None => md.push_str(" **> 50** |"),
        }
    }
    md.push('\n');
    eprintln!("needed/{name}: {:.0} s", t0.elapsed().as_secs_f64());
}

fn table3(cfg: &Config) -> String {
    let mut md = String::new();
    writeln!(
        md,
        "\n#### Particles needed to match FastSLAM 2.0 (paper 003 Table 3)\n\nFor each world, the \
         target is FastSLAM 2.0's mean RMSE with the paper's particle count (35 or 50); the \
         table gives, per algorithm, the mean RMSE (± s.e., {} seeds) against the particle \
         count and the smallest count whose mean RMSE is at or below the target.",
        cfg.seeds
    )
    .unwrap();
    needed(
        cfg,
        &mut md,
        "30 × 60 m, 300 m",
        &Scenario::table3_30x60(),
        35,
        "proposed 5 vs FastSLAM 2.0 35",
    );
    needed(
        cfg,
        &mut md,
        "100 × 100 m, 500 m",
        &Scenario::table3_100x100(),
        50,
        "proposed 10 vs FastSLAM 2.0 50",
    );
    md
}

/// Not one of paper 003's settings: its 50 × 50 m world with a 15 m sensor range (about 8
/// landmarks in view instead of 20) and 4× / 3× its control noise (σ_v = 0.2 m/s, σ_γ = 6°),
/// a regime where the number of particles matters.
fn hard_scenario() -> Scenario {
    Scenario {
        max_range: 15.0,
        sigma_v: 0.2,
        sigma_steer: 6f64.to_radians(),
        ..Scenario::paper_50x50()
    }
}

fn hard(cfg: &Config) -> String {
    let mut md = String::new();
    writeln!(
        md,
        "\n#### A harder regime (not a paper setting): 50 × 50 m, 60 landmarks, 15 m range, \
         σ_v = 0.2 m/s, σ_γ = 6°\n\nMean RMSE (± s.e., {} seeds) against the particle count and \
         the smallest count matching FastSLAM 2.0 with 35 particles.",
        cfg.seeds
    )
    .unwrap();
    needed(
        cfg,
        &mut md,
        "50 × 50 m, 120 m, 15 m range",
        &hard_scenario(),
        35,
        "not tested by the paper",
    );
    md
}

fn gamma(cfg: &Config) -> String {
    let mut md = String::new();
    let gammas = [0.5, 1.0, 2.0, 3.0, 5.0, 10.0, 30.0, 100.0, 1e6];
    let n = 10;
    let scenario = Scenario::paper_50x50();
    let logs = logs(&scenario, cfg.seeds, cfg.threads);
    writeln!(
        md,
        "\n#### H∞ attenuation level γ (θ = γ⁻²), 50 × 50 m world, {n} particles, {} seeds\n\n\
         RMSE (mean ± s.e.), the median pose NEES over all runs and states, the share of H∞ \
         updates that fell back to θ = 0, and PSO/GA passes per update. fs2 (EKF) for \
         reference in the last row.\n",
        cfg.seeds
    )
    .unwrap();
    md.push_str("| γ, m | hinf RMSE | hinf NEES | hinf fallbacks | pso-hinf RMSE | pso-hinf NEES | pso-hinf fallbacks | PSO passes/update |\n|---|---|---|---|---|---|---|---|\n");
    let summarise = |outs: &[Outcome]| {
        let r: Vec<f64> = outs.iter().map(|o| o.rmse).collect();
        let mut nees: Vec<f64> = outs
            .iter()
            .flat_map(|o| o.nees.iter().copied().filter(|x| !x.is_nan()))
            .collect();
        nees.sort_by(f64::total_cmp);
        let fb: u64 = outs.iter().map(|o| o.hinf_fallbacks).sum();
        let hu: u64 = outs.iter().map(|o| o.hinf_updates).sum::<u64>().max(1);
        let passes: u64 = outs.iter().map(|o| o.pso_iterations).sum();
        let updates: u64 = outs.iter().map(|o| o.updates).sum::<u64>().max(1);
        (
            mean(&r),
            sem(&r),
            nees.get(nees.len() / 2).copied().unwrap_or(f64::NAN),
            100.0 * fb as f64 / hu as f64,
            passes as f64 / updates as f64,
        )
    };
    let jobs: Vec<usize> = (0..logs.len()).collect();
    for g in gammas {
        write!(md, "| {g} |").unwrap();
        for algo in [Algorithm::HInfFastSlam2, Algorithm::PsoHInfFastSlam2] {
            let outs = par_map(&jobs, cfg.threads, |&s| {
                run(&logs[s], algo, n, s as u64, Some(g))
            });
            let (m, e, nees, fb, passes) = summarise(&outs);
            write!(md, " {m:.3} ± {e:.3} | {nees:.1} | {fb:.2}% |").unwrap();
            if algo == Algorithm::PsoHInfFastSlam2 {
                write!(md, " {passes:.2} |").unwrap();
            }
        }
        md.push('\n');
    }
    let outs = par_map(&jobs, cfg.threads, |&s| {
        run(&logs[s], Algorithm::FastSlam2, n, s as u64, None)
    });
    let (m, e, nees, _, _) = summarise(&outs);
    writeln!(md, "| fs2 | {m:.3} ± {e:.3} | {nees:.1} | — | | | | |").unwrap();

    let dir = shared_dir();
    if dir.join("fastslam_scenario_seed0.json").exists() {
        writeln!(
            md,
            "\nShared logs (seed0–2, 100 particles, {} filter seeds each): RMSE, m.\n",
            cfg.seeds
        )
        .unwrap();
        md.push_str("| γ, m | hinf RMSE | hinf fallbacks |\n|---|---|---|\n");
        let shared: Vec<PlanarLog> = (0..3)
            .map(|s| {
                let f = dir.join(format!("fastslam_scenario_seed{s}.json"));
                PlanarLog::from_json(&std::fs::read(f).unwrap()).unwrap()
            })
            .collect();
        let jobs: Vec<(usize, u64)> = (0..3)
            .flat_map(|l| (0..cfg.seeds).map(move |s| (l, s)))
            .collect();
        for g in gammas {
            let outs = par_map(&jobs, cfg.threads, |&(l, s)| {
                run(&shared[l], Algorithm::HInfFastSlam2, 100, s, Some(g))
            });
            let (m, e, _, fb, _) = summarise(&outs);
            writeln!(md, "| {g} | {m:.3} ± {e:.3} | {fb:.2}% |").unwrap();
        }
    }
    md
}

fn main() {
    let mut cfg = Config {
        seeds: 20,
        threads: std::thread::available_parallelism().map_or(2, |n| n.get()),
        out: Path::new(env!("CARGO_MANIFEST_DIR")).join("target/fastslam_eval"),
    };
    let mut experiments = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--seeds" => cfg.seeds = args.next().and_then(|v| v.parse().ok()).expect("--seeds N"),
            "--threads" => {
                cfg.threads = args
                    .next()
                    .and_then(|v| v.parse().ok())
                    .expect("--threads T")
            }
            "--out" => cfg.out = args.next().expect("--out DIR").into(),
            "particles" | "shared" | "nees" | "table3" | "gamma" | "hard" => experiments.push(a),
            other => panic!("unknown argument {other}"),
        }
    }
    if experiments.is_empty() {
        experiments = ["gamma", "particles", "shared", "nees", "table3"]
            .map(String::from)
            .to_vec();
    }
    for e in experiments {
        let t0 = Instant::now();
        let md = match e.as_str() {
            "particles" => particles(&cfg),
            "shared" => shared(&cfg),
            "nees" => nees(&cfg),
            "table3" => table3(&cfg),
            "hard" => hard(&cfg),
            _ => gamma(&cfg),
        };
        println!("{md}");
        eprintln!("{e}: {:.0} s", t0.elapsed().as_secs_f64());
    }
}
