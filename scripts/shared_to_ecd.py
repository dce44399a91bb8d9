#!/usr/bin/env python3
"""Converts the AEDAT4 recordings in ../shared/data/aedat4/ to ECD text for
`examples/denoise_eval.rs` (and anything else that reads ECD text), using dv-processing's own
reader. Writes target/shared_ecd/<stem>/events.txt and target/shared_ecd/<stem>/sensor.txt
(`WxH`). Skips with a message when ../shared/data is absent.

    pip install dv-processing numpy
    python3 scripts/shared_to_ecd.py

These recordings are not all embeddable (see ../shared/data/README.md), so the converted text
stays under target/, outside the repository.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import evstream_py as ev  # noqa: E402


def main() -> int:
    if not ev.shared_available():
        print(f"skipping: {ev.SHARED} is absent")
        return 0
    try:
        import dv_processing  # noqa: F401
    except ImportError:
        sys.exit("dv-processing is not installed: pip install dv-processing")
    out_root = ev.ROOT / "target" / "shared_ecd"
    for path in sorted((ev.SHARED / "aedat4").glob("*.aedat4")):
        events, sensor = ev.read_aedat4_events(path)
        if events is None or len(events) == 0:
            print(f"{path.name}: no events, skipped")
            continue
        out = out_root / path.stem
        out.mkdir(parents=True, exist_ok=True)
        ev.write_ecd(out / "events.txt", events)
        (out / "sensor.txt").write_text(f"{sensor[0]}x{sensor[1]}\n")
        span = (int(events["t"][-1]) - int(events["t"][0])) / 1e6
        print(f"{path.name}: {len(events)} events, {sensor[0]}x{sensor[1]}, {span:.3f} s -> {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
