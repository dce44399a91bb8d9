#!/usr/bin/env python3
"""An independent FastSLAM 1.0 (numpy, vectorised over particles) on the shared planar logs, to
check `evstream slam --algo fs1` statistically: the two use different random streams, so only the
distribution of the RMSE over filter seeds can agree.

Two modes:
- `--mode evstream` — evstream's choices: resample when N_eff < N/2 (systematic), the step's
  estimate from the weighted set before resampling, circular mean of the heading;
- `--mode pythonrobotics` — the PythonRobotics FastSLAM 1.0 example's choices (the code that made
  the logs and the README's reference figure): resample when N_eff < N/1.5 (one uniform draw per
  particle, stratified), estimate after resampling, linear weighted mean of the heading.

Both: control noise ~ N(0, R_filter) per particle and step, landmark EKF with Q_filter, landmark
initialised from its first observation, weight N(z; h(s, mu), H P H' + Q) per observation of a
mapped landmark. Position RMSE over all states including the initial one.

    python3 scripts/fastslam1_reference.py [--seeds 20] [--particles 100] [--mode evstream]

Reads ../shared/data/planar_slam/ (or $EVSTREAM_SHARED_DATA/planar_slam/) and runs the evstream
binary on the same logs (`cargo build --release` first); skips with a message when the logs are
absent. Needs numpy.
"""

import argparse
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def shared_dir():
    env = os.environ.get("EVSTREAM_SHARED_DATA")
    candidates = [Path(env) / "planar_slam"] if env else []
    candidates += [ROOT.parent / "shared/data/planar_slam", ROOT.parent.parent / "shared/data/planar_slam"]
    for c in candidates:
        if (c / "fastslam_scenario_seed0.json").exists():
            return c
    return None


def wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def run(log, n, seed, mode):
    rng = np.random.default_rng(seed)
    dt = log["dt"]
    q = np.diag(log["Q_filter"])  # observation
    r_std = np.sqrt(np.array(log["R_filter"]))  # control
    k = 1 + max(int(o[2]) for s in log["steps"] for o in s["z"])
    x = np.zeros((n, 3))
    lm = np.zeros((n, k, 2))
    lp = np.zeros((n, k, 2, 2))
    seen = np.zeros(k, bool)
    logw = np.zeros(n)
    est = [np.zeros(3)]
    truth = [np.zeros(3)] + [np.array(s["x_true"]) for s in log["steps"]]
    thr = n / 2 if mode == "evstream" else n / 1.5
    for s in log["steps"]:
        u = np.array(s["ud"]) + rng.standard_normal((n, 2)) * r_std
        th = x[:, 2].copy()
        x[:, 0] += u[:, 0] * dt * np.cos(th)
        x[:, 1] += u[:, 0] * dt * np.sin(th)
        x[:, 2] = wrap(th + u[:, 1] * dt)
        for rr, bb, idf in s["z"]:
            i = int(idf)
            if not seen[i]:
                c, sn = np.cos(x[:, 2] + bb), np.sin(x[:, 2] + bb)
                lm[:, i, 0] = x[:, 0] + rr * c
                lm[:, i, 1] = x[:, 1] + rr * sn
                g = np.stack([np.stack([c, -rr * sn], -1), np.stack([sn, rr * c], -1)], -2)
                lp[:, i] = g @ q @ np.swapaxes(g, -1, -2)
                seen[i] = True
                continue
            d = lm[:, i] - x[:, :2]
            d2 = (d**2).sum(1)
            dd = np.sqrt(d2)
            zp = np.stack([dd, wrap(np.arctan2(d[:, 1], d[:, 0]) - x[:, 2])], -1)
            h = np.stack(
                [np.stack([d[:, 0] / dd, d[:, 1] / dd], -1), np.stack([-d[:, 1] / d2, d[:, 0] / d2], -1)], -2
            )
            p = lp[:, i]
            pht = p @ np.swapaxes(h, -1, -2)
            sm = h @ pht + q
            v = np.array([rr, bb]) - zp
            v[:, 1] = wrap(v[:, 1])
            sinv = np.linalg.inv(sm)
            maha = np.einsum("ni,nij,nj->n", v, sinv, v)
            logw += -0.5 * maha - math.log(2 * math.pi) - 0.5 * np.log(np.linalg.det(sm))
            kk = pht @ sinv
            lm[:, i] += np.einsum("nij,nj->ni", kk, v)
            lp[:, i] = p - kk @ sm @ np.swapaxes(kk, -1, -2)
        w = np.exp(logw - logw.max())
        w /= w.sum()
        if mode == "evstream":
            est.append(estimate(x, w, circular=True))
        if s["z"] and 1.0 / (w @ w) < thr:
            if mode == "evstream":
                pos = (rng.random() + np.arange(n)) / n
            else:
                pos = (np.arange(n) + rng.random(n)) / n
            idx = np.minimum(np.searchsorted(np.cumsum(w), pos, side="right"), n - 1)
            x, lm, lp = x[idx].copy(), lm[idx].copy(), lp[idx].copy()
            logw = np.zeros(n)
            w = np.full(n, 1.0 / n)
        if mode != "evstream":
            est.append(estimate(x, w, circular=False))
    e = np.array(est)
    t = np.array(truth)
    return float(np.sqrt(np.mean(((e[:, :2] - t[:, :2]) ** 2).sum(1))))


def estimate(x, w, circular):
    yaw = math.atan2((w * np.sin(x[:, 2])).sum(), (w * np.cos(x[:, 2])).sum()) if circular else wrap(w @ x[:, 2])
    return np.array([w @ x[:, 0], w @ x[:, 1], yaw])


def evstream_rmse(path, n, seed):
    exe = ROOT / "target/release/evstream"
    out = subprocess.run(
        [str(exe), "slam", str(path), "--algo", "fs1", "--particles", str(n), "--seed", str(seed)],
        check=True,
        capture_output=True,
        text=True,
    )
    return json.loads(out.stdout)["pos_rmse"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--particles", type=int, default=100)
    ap.add_argument("--mode", choices=["evstream", "pythonrobotics"], default="evstream")
    a = ap.parse_args()
    d = shared_dir()
    if d is None:
        print("fastslam1_reference: ../shared/data/planar_slam not found — skipping")
        return 0
    print(f"FastSLAM 1.0, {a.particles} particles, {a.seeds} filter seeds, numpy mode {a.mode}")
    print("| log | numpy mean [min–max] | evstream fs1 mean [min–max] |\n|---|---|---|")
    for i in range(3):
        path = d / f"fastslam_scenario_seed{i}.json"
        log = json.loads(path.read_text())
        ref = [run(log, a.particles, s, a.mode) for s in range(a.seeds)]
        ours = [evstream_rmse(path, a.particles, s) for s in range(a.seeds)]
        f = lambda v: f"{np.mean(v):.2f} [{min(v):.2f}–{max(v):.2f}]"
        print(f"| seed{i} | {f(ref)} | {f(ours)} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
