"""Helpers shared by the reference-check scripts: building the evstream binary, exact ECD text
I/O with numpy, and loading recordings with dv-processing.

Not needed by the tests. Requires numpy; dv-processing where noted (`pip install dv-processing`).
"""

from __future__ import annotations

import collections
import json
import os
import subprocess
import sys
import time
from decimal import ROUND_HALF_UP, Decimal
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def _shared_data() -> Path:
    """../shared/data beside the checkout (or beside its parent, for a git worktree in a
    subfolder); $EVSTREAM_SHARED_DATA overrides."""
    if os.environ.get("EVSTREAM_SHARED_DATA"):
        return Path(os.environ["EVSTREAM_SHARED_DATA"])
    for base in (ROOT.parent, ROOT.parent.parent):
        if (base / "shared" / "data").is_dir():
            return base / "shared" / "data"
    return ROOT.parent / "shared" / "data"


SHARED = _shared_data()
BIN = ROOT / "target" / "release" / "evstream"

EVENT_DTYPE = np.dtype([("t", "<i8"), ("x", "<u2"), ("y", "<u2"), ("p", "u1")])


def build_release() -> Path:
    """Builds the evstream CLI in release mode and returns its path."""
    subprocess.run(
        ["cargo", "build", "--release", "--quiet", "--bin", "evstream"],
        cwd=ROOT,
        check=True,
    )
    return BIN


def seconds_to_us(text: str) -> int:
    """Exact decimal seconds to integer microseconds, halves away from zero (as evstream)."""
    return int((Decimal(text) * 1_000_000).quantize(Decimal(1), rounding=ROUND_HALF_UP))


def read_ecd(path: Path) -> np.ndarray:
    """Reads ECD `t x y p` text exactly into a structured array."""
    ts, xs, ys, ps = [], [], [], []
    with open(path) as f:
        for line in f:
            parts = line.split()
            if not parts or parts[0].startswith("#"):
                continue
            ts.append(seconds_to_us(parts[0]))
            xs.append(int(parts[1]))
            ys.append(int(parts[2]))
            ps.append(1 if parts[3] in ("1", "+1") else 0)
    out = np.empty(len(ts), dtype=EVENT_DTYPE)
    out["t"], out["x"], out["y"], out["p"] = ts, xs, ys, ps
    return out


def write_ecd(path: Path, ev: np.ndarray) -> None:
    """Writes events as ECD text with six decimals (exact for integer microseconds)."""
    t = ev["t"].astype(np.int64)
    sign = np.where(t < 0, "-", "")
    a = np.abs(t)
    with open(path, "w") as f:
        f.writelines(
            f"{s}{q}.{r:06d} {x} {y} {p}\n"
            for s, q, r, x, y, p in zip(
                sign, a // 1_000_000, a % 1_000_000, ev["x"], ev["y"], ev["p"]
            )
        )


def run_evstream(input_path: Path, sensor: tuple[int, int], pipeline: str, output: Path) -> dict:
    """Runs `evstream run` and returns its stats JSON."""
    proc = subprocess.run(
        [
            str(BIN),
            "run",
            str(input_path),
            "--sensor",
            f"{sensor[0]}x{sensor[1]}",
            "--pipeline",
            pipeline,
            "--output",
            str(output),
            "--stats-json",
            "-",
        ],
        capture_output=True,
        text=True,
    )
    if proc.returncode != 0:
        sys.exit(f"evstream failed on {input_path}: {proc.stderr}")
    return json.loads(proc.stdout)


def to_dv_store(ev: np.ndarray):
    """A dv.EventStore holding `ev` (dv-processing has no bulk constructor: one call per event)."""
    import dv_processing as dv

    store = dv.EventStore()
    push = store.push_back
    for t, x, y, p in zip(ev["t"].tolist(), ev["x"].tolist(), ev["y"].tolist(), ev["p"].tolist()):
        push(t, x, y, bool(p))
    return store


def from_dv_store(store) -> np.ndarray:
    """The events of a dv.EventStore as a structured array."""
    raw = store.numpy()
    out = np.empty(len(raw), dtype=EVENT_DTYPE)
    if len(raw):
        out["t"] = raw["timestamp"]
        out["x"] = raw["x"]
        out["y"] = raw["y"]
        out["p"] = raw["polarity"]
    return out


def read_aedat4_events(path: Path):
    """Events and sensor size of an AEDAT4 file, read with dv-processing."""
    import dv_processing as dv

    rec = dv.io.MonoCameraRecording(str(path))
    if not rec.isEventStreamAvailable():
        return None, None
    store = dv.EventStore()
    while rec.isRunning():
        batch = rec.getNextEventBatch()
        if batch is not None:
            store.add(batch)
    res = rec.getEventResolution()
    return from_dv_store(store), (int(res[0]), int(res[1]))


def shared_available() -> bool:
    """True if ../shared/data is present (scripts skip its recordings otherwise)."""
    return SHARED.is_dir()


def env_flag(name: str) -> bool:
    """True if the environment variable `name` is set to anything but "" or "0"."""
    return os.environ.get(name, "") not in ("", "0")


def require_dv() -> None:
    """Exits with an install hint if dv-processing is missing."""
    try:
        import dv_processing  # noqa: F401
    except ImportError:
        sys.exit("dv-processing is not installed: pip install dv-processing")


# --- comparing outputs --------------------------------------------------------------------------


def same_events(ours: np.ndarray, theirs: np.ndarray) -> bool:
    """True if both arrays hold the same events in the same order."""
    return len(ours) == len(theirs) and bool(np.all(ours == theirs))


def describe_difference(ours: np.ndarray, theirs: np.ndarray) -> str:
    """One line saying where two event arrays differ (first position, or the multiset difference)."""
    if len(ours) == len(theirs):
        bad = np.nonzero(ours != theirs)[0]
        return f"{len(bad)} positions differ, first at output index {bad[0]}: ours {ours[bad[0]]}, dv {theirs[bad[0]]}"
    a = collections.Counter(map(tuple, ours.tolist()))
    b = collections.Counter(map(tuple, theirs.tolist()))
    only_ours, only_dv = a - b, b - a
    return (
        f"lengths {len(ours)} vs dv {len(theirs)}; {sum(only_ours.values())} only in ours "
        f"(e.g. {list(only_ours)[:3]}), {sum(only_dv.values())} only in dv (e.g. {list(only_dv)[:3]})"
    )


def check_stage_against_dv(name, events, sensor, pipeline, window_us, dv_filter, tmp: Path) -> bool:
    """Runs `events` through `evstream run --pipeline PIPELINE` (CLI, ECD reader and writer
    included) and through `dv_filter(events, sensor, window_us)`; prints one line, returns
    True if the outputs are identical."""
    inp, out = tmp / "in.txt", tmp / "out.txt"
    write_ecd(inp, events)
    stats = run_evstream(inp, sensor, pipeline, out)
    ours = read_ecd(out)
    theirs = dv_filter(events, sensor, window_us)
    same = same_events(ours, theirs)
    stage = stats["stages"][0]
    assert stage["in"] == len(events) and stage["out"] == len(ours), stats
    verdict = "identical" if same else "DIFFERENT: " + describe_difference(ours, theirs)
    print(
        f"{name:<34} {sensor[0]:>4}x{sensor[1]:<4} window {window_us:>7} us  "
        f"in {len(events):>8}  kept {len(ours):>8} (dv {len(theirs):>8})  {verdict}"
    )
    return same


# --- inputs for the reference checks ------------------------------------------------------------


def sim_edges(tmp: Path, sensor: tuple[int, int], duration_ms: int, noise_hz: float, seed: int) -> np.ndarray:
    """Events of `evstream sim edges` (moving edges plus background noise)."""
    path = tmp / "synth.txt"
    subprocess.run(
        [str(BIN), "sim", "edges", "--sensor", f"{sensor[0]}x{sensor[1]}", "--duration-ms",
         str(duration_ms), "--noise-hz", str(noise_hz), "--seed", str(seed), "--out", str(path)],
        check=True, capture_output=True,
    )
    return read_ecd(path)


def numpy_streams(rng: np.random.Generator, quick: bool):
    """(name, events, sensor) triples aimed at the corners of the filters' semantics: time
    starting at 0 (dv's maps start at time 0), many equal timestamps, every border pixel, 2x2 to
    1280x720 sensors, epoch-scale time."""
    def make(t, x, y, p):
        out = np.empty(len(t), dtype=EVENT_DTYPE)
        order = np.argsort(t, kind="stable")
        out["t"], out["x"], out["y"], out["p"] = t[order], x[order], y[order], p[order]
        return out

    n = 20_000 if quick else 200_000
    for w, h in [(2, 2), (17, 9), (346, 260), (1280, 720)]:
        # Uniform noise from t = 0 with coarse timestamps (many ties): exercises the zero map.
        t = rng.integers(0, n * 20, n)
        yield f"uniform from t=0 ({w}x{h})", make(t, rng.integers(0, w, n), rng.integers(0, h, n), rng.integers(0, 2, n)), (w, h)
    # Random walk at epoch-scale time: clustered support, equal timestamps.
    steps = rng.integers(-1, 2, (n, 2))
    xy = np.cumsum(steps, axis=0)
    x = np.mod(xy[:, 0], 346)
    y = np.mod(xy[:, 1], 260)
    t = 1_601_382_329_000_000 + np.cumsum(rng.choice([0, 0, 1, 50, 300, 3000], n))
    yield "random walk, epoch time", make(t, x, y, rng.integers(0, 2, n)), (346, 260)
    # Every border pixel, repeatedly.
    w, h = 64, 48
    border = [(i, 0) for i in range(w)] + [(i, h - 1) for i in range(w)] + [(0, j) for j in range(h)] + [(w - 1, j) for j in range(h)]
    bx = np.array([b[0] for b in border] * 20)
    by = np.array([b[1] for b in border] * 20)
    t = 10_000 + np.arange(len(bx)) * 7
    yield "border pixels", make(t, bx, by, np.zeros(len(bx), dtype=int)), (w, h)


def reference_inputs(tmp: Path, rng: np.random.Generator, quick: bool):
    """Every input of the dv reference checks as (name, events, sensor, depth): the bundled ECD
    slices (depth 0: all windows), the AEDAT4 recordings of ../shared/data (skipped with a
    message when absent), `sim edges` on three sensor sizes, then `numpy_streams` (depth 0).
    `depth` 1 marks the inputs a check runs with fewer windows."""
    for slice_dir in sorted((ROOT / "data" / "ecd").iterdir()):
        if (slice_dir / "events.txt").is_file():
            yield f"ecd/{slice_dir.name}", read_ecd(slice_dir / "events.txt"), (240, 180), 0
    if shared_available():
        for path in sorted((SHARED / "aedat4").glob("*.aedat4")):
            events, sensor = read_aedat4_events(path)
            if events is not None:
                yield f"aedat4/{path.stem}", events, sensor, 1
    else:
        print(f"skipping the AEDAT4 recordings: {SHARED} is absent")
    for sensor, seed in [((346, 260), 1), ((640, 480), 2), ((31, 7), 3)]:
        yield f"sim edges seed {seed}", sim_edges(tmp, sensor, 200 if quick else 600, 5, seed), sensor, 1
    for name, events, sensor in numpy_streams(rng, quick):
        yield name, events, sensor, 0


# --- timing -------------------------------------------------------------------------------------


def real_shapes_5m() -> np.ndarray:
    """The bundled ECD shapes_rotation slice (DAVIS240C) repeated to 5 M events, copy k shifted by
    k * (span + 1 ms): the `real_shapes_5m` stream of benches/common/mod.rs."""
    base = read_ecd(ROOT / "data" / "ecd" / "shapes_rotation" / "events.txt")
    span = int(base["t"][-1] - base["t"][0]) + 1000
    copies = -(-5_000_000 // len(base))
    out = np.concatenate([base] * copies)
    out["t"] = out["t"] + np.repeat(np.arange(copies, dtype=np.int64) * span, len(base))
    return out


def bench_streams(tmp: Path) -> dict:
    """The two streams of the denoiser benches, name -> (events, sensor): `real_shapes_5m` and
    `synthetic_346x260` (`evstream sim edges --sensor 346x260 --duration-ms 2000 --noise-hz 1
    --seed 1`), built identically to benches/common/mod.rs."""
    return {
        "real_shapes_5m": (real_shapes_5m(), (240, 180)),
        "synthetic_346x260": (sim_edges(tmp, (346, 260), 2000, 1, 1), (346, 260)),
    }


def time_dv_filter(make_filter, store, runs: int, clock=time.thread_time) -> tuple[list[float], object]:
    """Times `accept(store)` + `generateEvents()` of a fresh `make_filter()` `runs` times with
    `clock` (thread CPU time by default: dv's filters run in the calling thread, and on a shared
    machine wall time mostly measures descheduling); returns the times in seconds and the last
    output."""
    times, out = [], None
    for _ in range(runs):
        f = make_filter()
        a = clock()
        f.accept(store)
        out = f.generateEvents()
        times.append(clock() - a)
    return times, out


def criterion_median_s(*bench_path: str) -> float:
    """The median of a criterion benchmark (target/criterion/<bench_path>/new), in seconds."""
    est = ROOT.joinpath("target", "criterion", *bench_path, "new", "estimates.json")
    return json.loads(est.read_text())["median"]["point_estimate"] * 1e-9
