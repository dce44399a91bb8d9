#!/usr/bin/env python3
"""Checks evstream's `knoise` stage against dv-processing's KNoiseFilter, event for event, on
real recordings and synthetic streams (the same inputs as check_baf_against_dv.py). Reports
every difference; exits 1 if any.

    pip install dv-processing numpy
    python3 scripts/check_knoise_against_dv.py [--quick]

dv's KNoiseFilter takes a resolution and a time window only (default 1 ms); its semantics were
established by probing it (see src/filter/knoise.rs) and are checked here in bulk:
- the bundled ECD slices in data/ecd/ (DAVIS240C);
- the AEDAT4 recordings in ../shared/data/aedat4/ (DAVIS346, DVXplorer), read with dv-processing
  itself — skipped with a message when ../shared/data is absent;
- `evstream sim edges` streams (moving edges plus noise) on several sensor sizes;
- numpy streams aimed at the corners: time starting at 0 (dv's memory starts at time 0,
  coordinate 0, OFF), many equal timestamps, every border pixel, 2x2 to 1280x720 sensors,
  epoch-scale time, windows from 1 us to 1 s.

Each input goes through `evstream run --pipeline knoise(window_us=W) --output out.txt` (so the
CLI, the ECD reader and writer are checked too) and through dv's filter in one accept() call.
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


def dv_knoise(events: np.ndarray, sensor: tuple[int, int], window_us: int) -> np.ndarray:
    import dv_processing as dv

    f = dv.noise.KNoiseFilter(sensor, datetime.timedelta(microseconds=window_us))
    f.accept(ev.to_dv_store(events))
    return ev.from_dv_store(f.generateEvents())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="smaller synthetic streams, fewer windows")
    args = ap.parse_args()
    ev.require_dv()
    ev.build_release()
    windows = [1000, 5000] if args.quick else [1, 500, 1000, 5000, 1_000_000]
    ok = True
    rng = np.random.default_rng(20261216)
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        for name, events, sensor, depth in ev.reference_inputs(tmp, rng, args.quick):
            for wnd in windows if depth == 0 else windows[:3]:
                ok &= ev.check_stage_against_dv(name, events, sensor, f"knoise(window_us={wnd})", wnd, dv_knoise, tmp)
    print("ALL IDENTICAL" if ok else "DIFFERENCES FOUND")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
