"""Helpers shared by the reference-check scripts: building the evstream binary, exact ECD text
I/O with numpy, and loading recordings with dv-processing.

Not needed by the tests. Requires numpy; dv-processing where noted (`pip install dv-processing`).
"""

from __future__ import annotations

import os
import subprocess
import sys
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
    import json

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
    return os.environ.get(name, "") not in ("", "0")
