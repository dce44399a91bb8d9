"""Paper 000's feature-coverage claim on more recordings, and two checks of the Rust measurement.

    python3 scripts/saliency_coverage.py            # needs numpy, dv-processing

1. **More recordings.** The AEDAT4 recordings in ../shared/data/aedat4 (or
   $EVSTREAM_SHARED_DATA/aedat4) (DAVIS346, DVXplorer; read
   with dv-processing) are written as ECD text into a temporary folder and measured by
   `cargo run --release --example saliency_coverage` — the same table as for the bundled slices.
   Skipped with a message when ../shared/data is absent.
2. **The example's Harris detector, re-implemented.** For every recording, `evstream run
   --pipeline saliency(keep=q)` writes the kept events; a numpy Harris detector written from the
   definition in examples/saliency_coverage/harris.rs computes the "detectable" coverage, which
   must agree with the example's table to within 1 percentage point (floating-point ties aside
   the two are the same computation).
3. **Another detector.** OpenCV's good-features-to-track (Shi–Tomasi, via dv-processing's
   ImageFeatureDetector, 200 points, its defaults) on the same accumulated images (counts scaled
   to 8 bits at the 99th percentile): share of the full image's points with a point of the
   sampled image within 3 px, for saliency and for random sampling at the same kept fraction.

Not needed by the tests.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from evstream_py import (  # noqa: E402
    ROOT,
    SHARED,
    build_release,
    read_aedat4_events,
    read_ecd,
    run_evstream,
    write_ecd,
)

QUALITY, MIN_DISTANCE, BORDER, TOL = 0.01, 5.0, 4, 3
KEEPS = [0.5, 0.3, 0.2]


def kernel(sigma: float) -> np.ndarray:
    r = int(np.ceil(3 * sigma))
    k = np.array([np.exp(-(i * i) / (2 * sigma * sigma)) for i in range(-r, r + 1)])
    total = 0.0
    for v in k:  # sequential, as the Rust code sums
        total += v
    return k / total


def blur(img: np.ndarray, sigma: float) -> np.ndarray:
    k = kernel(sigma)
    r = len(k) // 2
    h, w = img.shape
    p = np.pad(img, ((0, 0), (r, r)), mode="edge")
    tmp = np.zeros_like(img)
    for i, kv in enumerate(k):
        tmp = tmp + kv * p[:, i : i + w]
    p = np.pad(tmp, ((r, r), (0, 0)), mode="edge")
    out = np.zeros_like(img)
    for i, kv in enumerate(k):
        out = out + kv * p[i : i + h, :]
    return out


def response(img: np.ndarray) -> np.ndarray:
    s = blur(img, 1.0)
    gx = np.zeros_like(s)
    gy = np.zeros_like(s)
    gx[1:-1, 1:-1] = (s[1:-1, 2:] - s[1:-1, :-2]) / 2.0
    gy[1:-1, 1:-1] = (s[2:, 1:-1] - s[:-2, 1:-1]) / 2.0
    a, b, c = blur(gx * gx, 1.5), blur(gy * gy, 1.5), blur(gx * gy, 1.5)
    return a * b - c * c - 0.04 * (a + b) * (a + b)


def corners(r: np.ndarray) -> list[tuple[int, int]]:
    h, w = r.shape
    thr = QUALITY * r.max()
    if thr <= 0 or w <= 2 * BORDER or h <= 2 * BORDER:
        return []
    p = np.pad(r, 1, constant_values=-np.inf)
    is_max = np.ones_like(r, dtype=bool)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            is_max &= r >= p[1 + dy : 1 + dy + h, 1 + dx : 1 + dx + w]
    mask = is_max & (r > thr)
    mask[:BORDER, :] = mask[h - BORDER :, :] = False
    mask[:, :BORDER] = mask[:, w - BORDER :] = False
    ys, xs = np.nonzero(mask)  # row-major, as the Rust scan
    order = np.argsort(-r[ys, xs], kind="stable")
    out: list[tuple[int, int]] = []
    for i in order:
        x, y = int(xs[i]), int(ys[i])
        if all((px - x) ** 2 + (py - y) ** 2 >= MIN_DISTANCE**2 for px, py in out):
            out.append((x, y))
    return out


def found(ref: list[tuple[int, int]], r: np.ndarray) -> int:
    thr = QUALITY * r.max()
    if thr <= 0:
        return 0
    h, w = r.shape
    return sum(
        1
        for x, y in ref
        if r[max(0, y - TOL) : min(h, y + TOL + 1), max(0, x - TOL) : min(w, x + TOL + 1)].max() >= thr
    )


def image(ev: np.ndarray, sensor: tuple[int, int]) -> np.ndarray:
    img = np.zeros((sensor[1], sensor[0]))
    np.add.at(img, (ev["y"].astype(int), ev["x"].astype(int)), 1.0)
    return img


def kept_mask(full: np.ndarray, kept: np.ndarray) -> np.ndarray:
    """Which events of `full` are in its subsequence `kept` (greedy in-order matching)."""
    mask = np.zeros(len(full), dtype=bool)
    keys = list(zip(full["t"].tolist(), full["x"].tolist(), full["y"].tolist(), full["p"].tolist()))
    j = 0
    for k in zip(kept["t"].tolist(), kept["x"].tolist(), kept["y"].tolist(), kept["p"].tolist()):
        while keys[j] != k:
            j += 1
        mask[j] = True
        j += 1
    return mask


def gftt_points(img: np.ndarray, sensor: tuple[int, int]) -> np.ndarray:
    import dv_processing as dv

    nz = img[img > 0]
    scale = 255.0 / max(np.percentile(nz, 99), 1.0) if len(nz) else 1.0
    img8 = np.clip(img * scale, 0, 255).astype(np.uint8)
    det = dv.features.ImageFeatureDetector(sensor)
    pts = det.runDetection(dv.Frame(0, img8), 200)
    return np.array([k.pt for k in pts], dtype=float).reshape(-1, 2)


def strict(ref: np.ndarray, pts: np.ndarray) -> tuple[int, int]:
    if len(ref) == 0:
        return 0, 0
    if len(pts) == 0:
        return 0, len(ref)
    d = np.sqrt(((ref[:, None, :] - pts[None, :, :]) ** 2).sum(-1)).min(1)
    return int((d <= TOL).sum()), len(ref)


def example_table(files: list[tuple[Path, tuple[int, int]]]) -> dict[tuple[str, str], float]:
    """Runs the Rust example on `files` (all bundled slices when empty); {(recording, sampler): detectable %}."""
    args = []
    for path, (w, h) in files:
        args += [str(path), f"{w}x{h}"]
    proc = subprocess.run(
        ["cargo", "run", "--release", "--quiet", "--example", "saliency_coverage", "--", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    )
    print(proc.stdout)
    table = {}
    for line in proc.stdout.splitlines():
        m = re.match(r"\| (\S+) \| ([^|]+) \| \d+ / \d+ \| [\d.]+ % \| \d+ \| ([\d.]+) % \|", line)
        if m:
            table[(m.group(1), m.group(2).strip())] = float(m.group(3))
    return table


def check(name: str, path: Path, sensor: tuple[int, int], table: dict, tmp: Path) -> bool:
    full = read_ecd(path)
    window = sensor[0] * sensor[1] // 8
    n_win = len(full) // window
    rng = np.random.default_rng(7)
    ok = True
    for q in KEEPS:
        out = tmp / f"{name.replace('/', '_')}-{q}.txt"
        run_evstream(path, sensor, f"saliency(keep={q})", out)
        mask = kept_mask(full, read_ecd(out))
        rand = rng.random(len(full)) < mask.mean()
        fnd = ref_n = 0
        g = {"saliency": [0, 0], "random": [0, 0]}
        for k in range(n_win):
            sl = slice(k * window, (k + 1) * window)
            chunk = full[sl]
            ref = corners(response(image(chunk, sensor)))
            fnd += found(ref, response(image(chunk[mask[sl]], sensor)))
            ref_n += len(ref)
            gref = gftt_points(image(chunk, sensor), sensor)
            for label, m in (("saliency", mask), ("random", rand)):
                a, b = strict(gref, gftt_points(image(chunk[m[sl]], sensor), sensor))
                g[label][0] += a
                g[label][1] += b
        numpy_pct = 100.0 * fnd / max(ref_n, 1)
        rust_pct = table.get((name, f"saliency keep={q}"))
        agree = rust_pct is not None and abs(rust_pct - numpy_pct) <= 1.0
        ok &= agree
        print(
            f"{name:28s} keep={q}: kept {100 * mask.mean():5.1f} %; detectable numpy {numpy_pct:5.1f} % "
            f"vs example {rust_pct} % {'ok' if agree else 'MISMATCH'}; GFTT strict: saliency "
            f"{100 * g['saliency'][0] / max(g['saliency'][1], 1):5.1f} %, random "
            f"{100 * g['random'][0] / max(g['random'][1], 1):5.1f} %"
        )
    return ok


def main() -> None:
    build_release()
    ok = True
    with tempfile.TemporaryDirectory() as tmpdir:
        tmp = Path(tmpdir)
        bundled = [
            (f"ecd/{n}", ROOT / "data" / "ecd" / n / "events.txt", (240, 180))
            for n in ["shapes_rotation", "boxes_rotation", "dynamic_rotation", "poster_rotation"]
        ]
        print("== bundled ECD slices (Rust example)")
        table = example_table([])
        for name, path, sensor in bundled:
            ok &= check(name, path, sensor, table, tmp)
        # ../shared/data from the repository root; EVSTREAM_SHARED_DATA overrides it (worktrees).
        aedat = Path(os.environ.get("EVSTREAM_SHARED_DATA", SHARED)) / "aedat4"
        if not aedat.is_dir():
            print(f"\n{aedat} is absent: the AEDAT4 recordings are skipped.")
        else:
            files = []
            for f in sorted(aedat.glob("*.aedat4")):
                ev, res = read_aedat4_events(f)
                if ev is None:
                    continue
                ev = ev[np.argsort(ev["t"], kind="stable")]
                path = tmp / f"{f.stem}.txt"
                write_ecd(path, ev)
                files.append((f.stem + ".txt", path, res))
            print("\n== ../shared/data/aedat4 (Rust example)")
            table = example_table([(p, s) for _, p, s in files])
            for name, path, sensor in files:
                ok &= check(name, path, sensor, table, tmp)
    if not ok:
        sys.exit("the numpy detector disagrees with the example's")
    print("\nnumpy and Rust detectors agree on every recording.")


if __name__ == "__main__":
    main()
