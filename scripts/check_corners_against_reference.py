#!/usr/bin/env python3
"""Builds the public C++ reference corner detectors without ROS, runs them and evstream's
`fa_harris` / `arc_star` stages on the same events, compares the corner sets event for event and
times both detector loops in the same run.

    pip install numpy dv-processing      # dv-processing only for the AEDAT4 recordings
    apt-get install g++ libeigen3-dev   # or: pip install cmeel-eigen, then
                                        # EIGEN_INCLUDE=<site-packages>/cmeel.prefix/include/eigen3
    python3 scripts/check_corners_against_reference.py \
        --fa-harris-src DIR --arc-star-src DIR [--repeats 5] [--min-events 1000000]

DIR are checkouts of the references (not part of this repository):
- FA-Harris: github ruoxianglee/FA-Harris @ 64e6554a (files
  `include/fa_harris/include/fa_harris_detector.h`, `include/fa_harris/src/fa_harris_detector.cc`);
- Arc*: github ialzugaray/arc_star_ros @ 3d20199c (files `arc_star/include/acd/arc_star_detector.h`,
  `arc_star/src/arc_star_detector.cc`).
Defaults: `$EVSTREAM_REFS/fa_harris` and `$EVSTREAM_REFS/arc_star_ros` (EVSTREAM_REFS defaults to
/tmp/evstream-refs).

The reference sources are compiled unmodified except in a copy of each header: the sensor size
(`240`/`180` constants) is set to the recording's and `private:` reads `public:` (so the harness can
print FA-Harris' kernels), and two build variants are made:

- `published`: the references as published — timestamps in seconds as `double` (what ROS'
  `toSec()` and the Arc* app's `file >> t` give), `std::sort` in FA-Harris' patch selection, their
  CMake flags `-O3 -march=native`;
- `spec`: the semantics evstream implements (issue 8): timestamps in integer microseconds held
  exactly in `double` with the filter threshold set to 50000 (so `t > t_last + 50 ms` is exact),
  `std::stable_sort` (ties at the 25th newest pixel go to the first in scan order), `-O3`;
- `seconds` (FA-Harris only, where `published` differs): as published but with
  `std::stable_sort`, to tell the unstable sort's ties from the rounding of seconds.

Recordings: the bundled ECD slices (DAVIS240C), the AEDAT4 recordings of ../shared/data (read with
dv-processing; skipped with a message when absent), and `evstream sim edges` streams on 346x260
and 97x61 sensors (sensor size from configuration).

Timing: the detector loop alone, events already in memory, fresh detector per repeat, median of
--repeats, in thread CPU time (the machine is shared: wall time would count other processes'
slices) — the C++ loop in the harness, evstream's in `examples/corner_timing.rs` (the same
`is_corner` the stages call) — both on the recording repeated with shifted timestamps to at
least --min-events events. Report: shares of corners, ns/event, ratio. The corner sets compared
above come from `evstream run --pipeline fa_harris|arc_star --output` (the CLI path).
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import evstream_py as ev  # noqa: E402

HERE = Path(__file__).resolve().parent / "reference_corners"
REC = np.dtype([("t", "<i8"), ("x", "<u2"), ("y", "<u2"), ("p", "u1"), ("pad", "V3")])


def patch_header(text: str, width: int, height: int, micros: bool) -> str:
    text = re.sub(r"(sensor_width_\s*=\s*)240", rf"\g<1>{width}", text)
    text = re.sub(r"(sensor_height_\s*=\s*)180", rf"\g<1>{height}", text)
    text = re.sub(r"(kSensorWidth_\s*=\s*)240", rf"\g<1>{width}", text)
    text = re.sub(r"(kSensorHeight_\s*=\s*)180", rf"\g<1>{height}", text)
    if micros:
        text = text.replace("filter_threshold_ = 0.050", "filter_threshold_ = 50000.0")
    # The harness prints FA-Harris' kernels (`--print-kernels`): open the members to it.
    return text.replace("private:", "public:")


def build(fa_src: Path, arc_src: Path, size: tuple[int, int], variant: str, cache: Path) -> Path:
    out = cache / f"harness_{variant}_{size[0]}x{size[1]}"
    if out.exists():
        return out
    work = cache / f"src_{variant}_{size[0]}x{size[1]}"
    (work / "acd").mkdir(parents=True, exist_ok=True)
    micros = variant == "spec"
    fa_h = (fa_src / "include/fa_harris/include/fa_harris_detector.h").read_text()
    arc_h = (arc_src / "arc_star/include/acd/arc_star_detector.h").read_text()
    (work / "fa_harris_detector.h").write_text(patch_header(fa_h, *size, micros))
    (work / "acd" / "arc_star_detector.h").write_text(patch_header(arc_h, *size, micros))
    fa_cc = (fa_src / "include/fa_harris/src/fa_harris_detector.cc").read_text()
    if variant in ("spec", "seconds"):
        fa_cc = fa_cc.replace("sort(latest_event_.begin()", "stable_sort(latest_event_.begin()")
    (work / "fa_harris_detector.cc").write_text(fa_cc)
    shutil.copy(arc_src / "arc_star/src/arc_star_detector.cc", work / "arc_star_detector.cc")
    flags = ["-O3"] if variant == "spec" else ["-O3", "-march=native"]
    cmd = ["g++", "-std=c++14", *flags, "-w",
           "-I", str(work), "-I", str(HERE / "shim"),
           "-I", os.environ.get("EIGEN_INCLUDE", "/usr/include/eigen3"),
           str(HERE / "harness.cc"), str(work / "fa_harris_detector.cc"),
           str(work / "arc_star_detector.cc"), "-o", str(out)]
    subprocess.run(cmd, check=True)
    return out


def run_reference(binary: Path, which: str, events: np.ndarray, tmp: Path, repeats: int,
                  micros: bool) -> tuple[np.ndarray, float]:
    rec = np.zeros(len(events), dtype=REC)
    for k in ("t", "x", "y", "p"):
        rec[k] = events[k]
    src, flags = tmp / "events.bin", tmp / "flags.bin"
    rec.tofile(src)
    cmd = [str(binary), which, str(src), str(flags), str(repeats)] + (["--micros"] if micros else [])
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    ns = float(re.search(r"ns_per_event_median (\S+)", out).group(1))
    return np.fromfile(flags, dtype=np.uint8).astype(bool), ns


def run_evstream(stage: str, events: np.ndarray, size: tuple[int, int], tmp: Path) -> np.ndarray:
    """The corners `evstream run --pipeline STAGE --output` writes (the CLI path)."""
    path, out = tmp / "events.txt", tmp / "corners.txt"
    ev.write_ecd(path, events)
    ev.run_evstream(path, size, stage, out)
    return ev.read_ecd(out)


TIMING = ev.ROOT / "target" / "release" / "examples" / "corner_timing"


def time_evstream(stage: str, events: np.ndarray, size: tuple[int, int], tmp: Path,
                  repeats: int) -> tuple[np.ndarray, float]:
    """evstream's detector loop alone, in thread CPU time (examples/corner_timing.rs)."""
    rec = np.zeros(len(events), dtype=REC)
    for k in ("t", "x", "y", "p"):
        rec[k] = events[k]
    src, flags = tmp / "events.bin", tmp / "flags_rs.bin"
    rec.tofile(src)
    out = subprocess.run([str(TIMING), stage, str(src), str(flags), f"{size[0]}x{size[1]}",
                          str(repeats)], check=True, capture_output=True, text=True).stdout
    ns = float(re.search(r"ns_per_event_median (\S+)", out).group(1))
    return np.fromfile(flags, dtype=np.uint8).astype(bool), ns


def repeated(base: np.ndarray, min_events: int) -> np.ndarray:
    span = int(base["t"][-1] - base["t"][0]) + 1000
    copies = max(1, -(-min_events // len(base)))
    out = np.concatenate([base] * copies)
    out["t"] = out["t"] + np.repeat(np.arange(copies, dtype=np.int64) * span, len(base))
    return out


def kernel_bits(binary: Path, tmp: Path) -> list[str]:
    """The reference's Gaussian weights `h_` as hex bit patterns, row by row."""
    empty = tmp / "empty.bin"
    empty.write_bytes(b"")
    out = subprocess.run([str(binary), "fa_harris", str(empty), str(tmp / "f.bin"), "1",
                          "--print-kernels"], check=True, capture_output=True, text=True).stdout
    return [line.split()[3] for line in out.splitlines() if line.startswith("h ")]


def recordings(tmp: Path):
    for d in sorted((ev.ROOT / "data" / "ecd").iterdir()):
        if (d / "events.txt").exists():
            yield f"ecd/{d.name}", ev.read_ecd(d / "events.txt"), (240, 180)
    shared = Path(os.environ.get("EVSTREAM_SHARED", ev.SHARED))
    if shared.is_dir():
        for f in sorted((shared / "aedat4").glob("*.aedat4")):
            try:
                events, size = ev.read_aedat4_events(f)
            except Exception as e:  # noqa: BLE001
                print(f"  skipping {f.name}: {e}")
                continue
            if events is not None and len(events):
                yield f"aedat4/{f.stem}", events, size
    else:
        print(f"  {shared} absent (set EVSTREAM_SHARED): AEDAT4 recordings skipped")
    for size in [(346, 260), (97, 61)]:
        path = tmp / f"sim_{size[0]}x{size[1]}.txt"
        subprocess.run([str(ev.BIN), "sim", "edges", "--sensor", f"{size[0]}x{size[1]}",
                        "--duration-ms", "300", "--noise-hz", "2", "--seed", "7",
                        "--out", str(path)], check=True, capture_output=True)
        yield f"sim/edges_{size[0]}x{size[1]}", ev.read_ecd(path), size


def compare(events: np.ndarray, flags: np.ndarray, ours: np.ndarray) -> tuple[int, str]:
    theirs = events[flags]
    if len(theirs) == len(ours) and all(
        np.array_equal(theirs[k], ours[k]) for k in ("t", "x", "y", "p")
    ):
        return 0, "identical"
    # Count the symmetric difference of (t, x, y, p) multisets.
    a = {tuple(r) for r in theirs[["t", "x", "y", "p"]].tolist()}
    b = {tuple(r) for r in ours[["t", "x", "y", "p"]].tolist()}
    return len(a ^ b), f"{len(theirs)} vs {len(ours)} corners, {len(a ^ b)} differ"


def main() -> None:
    refs = Path(os.environ.get("EVSTREAM_REFS", "/tmp/evstream-refs"))
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fa-harris-src", type=Path, default=refs / "fa_harris")
    ap.add_argument("--arc-star-src", type=Path, default=refs / "arc_star_ros")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--min-events", type=int, default=1_000_000)
    ap.add_argument("--no-timing", action="store_true")
    args = ap.parse_args()
    for d in (args.fa_harris_src, args.arc_star_src):
        if not d.is_dir():
            sys.exit(f"{d}: reference checkout not found (see the docstring)")
    ev.build_release()
    subprocess.run(["cargo", "build", "--release", "--quiet", "--example", "corner_timing"],
                   cwd=ev.ROOT, check=True)
    failures = 0
    rows = []
    with tempfile.TemporaryDirectory() as t:
        tmp = Path(t)
        cache = tmp / "build"
        cache.mkdir()
        for variant in ("spec", "published"):
            bits = kernel_bits(build(args.fa_harris_src, args.arc_star_src, (240, 180), variant,
                                     cache), tmp)
            print(f"reference Gaussian h_ ({variant}): centre {bits[12]}, corner {bits[0]}")
        for name, events, size in recordings(tmp):
            print(f"{name}: {len(events)} events, {size[0]}x{size[1]}")
            for stage in ("fa_harris", "arc_star"):
                ours = run_evstream(stage, events, size, tmp)
                for variant in ("spec", "published"):
                    binary = build(args.fa_harris_src, args.arc_star_src, size, variant, cache)
                    flags, _ = run_reference(binary, stage, events, tmp, 1, variant == "spec")
                    diff, text = compare(events, flags, ours)
                    print(f"  {stage:9} vs reference ({variant:9}): {text}; "
                          f"{100 * flags.mean():.2f}% corners")
                    if variant == "spec" and diff:
                        failures += 1
                    if variant == "published" and diff and stage == "fa_harris":
                        binary = build(args.fa_harris_src, args.arc_star_src, size, "seconds",
                                       cache)
                        flags, _ = run_reference(binary, stage, events, tmp, 1, False)
                        _, text = compare(events, flags, ours)
                        print(f"  {stage:9} vs reference (seconds  ): {text}")
                if not args.no_timing:
                    long = repeated(events, args.min_events)
                    binary = build(args.fa_harris_src, args.arc_star_src, size, "published", cache)
                    flags, ref_ns = run_reference(binary, stage, long, tmp, args.repeats, False)
                    our_flags, our_ns = time_evstream(stage, long, size, tmp, args.repeats)
                    if not np.array_equal(flags, our_flags):
                        print(f"  note: {int((flags != our_flags).sum())} flags differ on the "
                              "timing stream (published build)")
                    rows.append((name, stage, len(long), 100 * our_flags.mean(), our_ns, ref_ns))
                    print(f"  {stage:9} timing on {len(long)} events: evstream {our_ns:.1f} "
                          f"ns/ev, reference {ref_ns:.1f} ns/ev ({ref_ns / our_ns:.2f}x)")
    if rows:
        print("\n| recording | detector | events | corners | evstream ns/ev | reference ns/ev | ratio |")
        print("|---|---|---|---|---|---|---|")
        for name, stage, n, share, ours, ref in rows:
            print(f"| {name} | {stage} | {n} | {share:.2f}% | {ours:.1f} | {ref:.1f} | "
                  f"{ref / ours:.2f}x |")
    if failures:
        sys.exit(f"{failures} comparisons against the `spec` build differ")
    print("\nall corner sets identical to the `spec` reference build")


if __name__ == "__main__":
    main()
