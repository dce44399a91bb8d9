#!/usr/bin/env python3
"""Checks evstream's `baf` stage against dv-processing's BackgroundActivityNoiseFilter, event for
event, on real recordings and synthetic streams. Reports every difference; exits 1 if any.

    pip install dv-processing numpy
    python3 scripts/check_baf_against_dv.py [--quick]

Inputs:
- the bundled ECD slices in data/ecd/ (DAVIS240C);
- the AEDAT4 recordings in ../shared/data/aedat4/ (DAVIS346, DVXplorer), read with dv-processing
  itself — skipped with a message when ../shared/data is absent;
- `evstream sim edges` streams (moving edges plus noise) on several sensor sizes;
- numpy streams built to hit the corners of the semantics: time starting at 0 (dv's map starts
  at 0), equal timestamps, events on every border pixel, tiny and large sensors, epoch-scale
  timestamps, windows from 1 µs to 1 s.

Each input goes through `evstream run --pipeline baf(window_us=W) --output out.txt` (so the CLI,
the ECD reader and writer are checked too) and through dv's filter in one accept() call.
"""

from __future__ import annotations

import argparse
import datetime
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import evstream_py as ev  # noqa: E402


def dv_baf(events: np.ndarray, sensor: tuple[int, int], window_us: int) -> np.ndarray:
    import dv_processing as dv

    f = dv.noise.BackgroundActivityNoiseFilter(
        sensor, backgroundActivityDuration=datetime.timedelta(microseconds=window_us)
    )
    f.accept(ev.to_dv_store(events))
    return ev.from_dv_store(f.generateEvents())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="smaller synthetic streams, fewer windows")
    args = ap.parse_args()
    ev.require_dv()
    ev.build_release()
    windows = [2000, 10000] if args.quick else [1, 500, 2000, 10000, 1_000_000]
    ok = True
    rng = np.random.default_rng(20261215)
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        for name, events, sensor, depth in ev.reference_inputs(tmp, rng, args.quick):
            for wnd in windows if depth == 0 else windows[:2]:
                ok &= ev.check_stage_against_dv(name, events, sensor, f"baf(window_us={wnd})", wnd, dv_baf, tmp)
    print("ALL IDENTICAL" if ok else "DIFFERENCES FOUND")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
