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
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import evstream_py as ev  # noqa: E402
from check_baf_against_dv import describe_difference, numpy_streams  # noqa: E402


def dv_knoise(events: np.ndarray, sensor: tuple[int, int], window_us: int) -> np.ndarray:
    import dv_processing as dv

    f = dv.noise.KNoiseFilter(sensor, datetime.timedelta(microseconds=window_us))
    f.accept(ev.to_dv_store(events))
    return ev.from_dv_store(f.generateEvents())


def check(name: str, events: np.ndarray, sensor: tuple[int, int], window_us: int, tmp: Path) -> bool:
    inp, out = tmp / "in.txt", tmp / "out.txt"
    ev.write_ecd(inp, events)
    stats = ev.run_evstream(inp, sensor, f"knoise(window_us={window_us})", out)
    ours = ev.read_ecd(out)
    theirs = dv_knoise(events, sensor, window_us)
    same = len(ours) == len(theirs) and bool(np.all(ours == theirs))
    stage = stats["stages"][0]
    assert stage["in"] == len(events) and stage["out"] == len(ours), stats
    verdict = "identical" if same else "DIFFERENT: " + describe_difference(ours, theirs)
    print(
        f"{name:<34} {sensor[0]:>4}x{sensor[1]:<4} window {window_us:>7} us  "
        f"in {len(events):>8}  kept {len(ours):>8} (dv {len(theirs):>8})  {verdict}"
    )
    return same


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="smaller synthetic streams, fewer windows")
    args = ap.parse_args()
    try:
        import dv_processing  # noqa: F401
    except ImportError:
        sys.exit("dv-processing is not installed: pip install dv-processing")
    ev.build_release()
    windows = [1000, 5000] if args.quick else [1, 500, 1000, 5000, 1_000_000]
    ok = True
    rng = np.random.default_rng(20261216)
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        for slice_dir in sorted((ev.ROOT / "data" / "ecd").iterdir()):
            if (slice_dir / "events.txt").is_file():
                events = ev.read_ecd(slice_dir / "events.txt")
                for wnd in windows:
                    ok &= check(f"ecd/{slice_dir.name}", events, (240, 180), wnd, tmp)
        if ev.shared_available():
            for path in sorted((ev.SHARED / "aedat4").glob("*.aedat4")):
                events, sensor = ev.read_aedat4_events(path)
                if events is None:
                    continue
                for wnd in windows[:3]:
                    ok &= check(f"aedat4/{path.stem}", events, sensor, wnd, tmp)
        else:
            print(f"skipping the AEDAT4 recordings: {ev.SHARED} is absent")
        for sensor, seed in [((346, 260), 1), ((640, 480), 2), ((31, 7), 3)]:
            synth = tmp / "synth.txt"
            subprocess.run(
                [str(ev.BIN), "sim", "edges", "--sensor", f"{sensor[0]}x{sensor[1]}", "--duration-ms",
                 "200" if args.quick else "600", "--noise-hz", "5", "--seed", str(seed), "--out", str(synth)],
                check=True, capture_output=True,
            )
            events = ev.read_ecd(synth)
            for wnd in windows[:3]:
                ok &= check(f"sim edges seed {seed}", events, sensor, wnd, tmp)
        for name, events, sensor in numpy_streams(rng, args.quick):
            for wnd in windows:
                ok &= check(name, events, sensor, wnd, tmp)
    print("ALL IDENTICAL" if ok else "DIFFERENCES FOUND")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
