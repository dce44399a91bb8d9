#!/usr/bin/env python3
"""Decoded events equal those of independent implementations, on every real recording.

For each file in ../shared/data/aedat4 and ../shared/data/prophesee (skipped with a message when
absent), evstream decodes it (`evstream convert FILE out.csv`) and the script compares, event for
event (t, x, y, polarity, in order):

- AEDAT4: dv-processing (MonoCameraRecording) and faery (aedat.Decoder); IMU and trigger counts
  against dv-processing. Then evstream's own writer: the file converted to AEDAT4 by evstream
  (events + IMU; LZ4, Zstd and uncompressed) is read back by dv-processing, and must hold the same events and the same IMU
  samples (g and deg/s, float32); and a Zstd-compressed copy written by dv-processing is decoded
  by evstream.
- EVT 2.0 / EVT 3.0 RAW: faery (evt.Decoder) and expelliarmus (Wizard). Where the two disagree
  the script locates the first difference and classifies it (see the EVT 3.0 note below).
  evstream's EVT 2.0 writer output is read back by faery and expelliarmus.
- DAT: no DAT recording is in the shared data; the EVT 2.0 recording is written as DAT 2 by faery's
  encoder and decoded by evstream, faery and expelliarmus.

EVT 3.0 note. Prophesee's specification says a TIME_HIGH value "is repeated 256 times (every
16 us)" within a TIME_LOW period, and that "after 4095us, the Time Low value wraps and returns to
0us, at which point the EVT_TIME_HIGH value should be incremented by 1" -- by the sensor, which
sends the next TIME_HIGH. expelliarmus increments its own time-high counter when TIME_LOW wraps
*and* applies the new TIME_HIGH, so every event after each 4096 us boundary is 4096 us late until
the next wrap count; faery (and OpenEB) add nothing on the TIME_LOW wrap. The script measures how
many events expelliarmus shifts and by how much.

Requires: pip install numpy dv-processing faery expelliarmus. Not needed by the tests.
Exit status 0 when every comparison that the spec decides (all but expelliarmus on EVT 3.0) holds.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import evstream_py as ev  # noqa: E402

DT = ev.EVENT_DTYPE


def ours(path: Path, tmp: Path, extra: list[str] | None = None) -> np.ndarray:
    out = tmp / (path.name + ".csv")
    proc = subprocess.run(
        [str(ev.BIN), "convert", str(path), str(out), "--quiet", *(extra or [])],
        capture_output=True,
        text=True,
    )
    if proc.returncode != 0:
        raise RuntimeError(f"evstream convert {path.name}: {proc.stderr.strip()}")
    raw = np.loadtxt(out, delimiter=",", skiprows=1, dtype=np.int64, ndmin=2)
    a = np.empty(len(raw), dtype=DT)
    if len(raw):
        a["t"], a["x"], a["y"], a["p"] = raw[:, 0], raw[:, 1], raw[:, 2], raw[:, 3]
    return a


def structured(t, x, y, p) -> np.ndarray:
    a = np.empty(len(t), dtype=DT)
    a["t"], a["x"], a["y"], a["p"] = t, x, y, p
    return a


def compare(a: np.ndarray, b: np.ndarray) -> str | None:
    """None if equal, else a description of the first difference."""
    if len(a) != len(b):
        n = min(len(a), len(b))
    else:
        n = len(a)
    for f in ("t", "x", "y", "p"):
        d = np.nonzero(a[f][:n].astype(np.int64) != b[f][:n].astype(np.int64))[0]
        if len(d):
            i = int(d[0])
            return f"first difference at event {i} ({f}): {a[i]} vs {b[i]}"
    if len(a) != len(b):
        return f"counts differ: {len(a)} vs {len(b)} (equal over the first {n})"
    return None


def report(name: str, reference: str, diff: str | None, n: int) -> bool:
    print(f"  {name:32s} vs {reference:14s} {'equal' if diff is None else 'DIFFERENT'} ({n} events)"
          + ("" if diff is None else f": {diff}"))
    return diff is None


def faery_aedat(path: Path) -> np.ndarray:
    import faery

    parts = []
    for track, packet in faery.aedat.Decoder(path):
        if track.data_type == "events":
            parts.append(structured(packet["t"], packet["x"], packet["y"], packet["on"]))
    return np.concatenate(parts) if parts else np.empty(0, DT)


def dv_imu_triggers(path: Path):
    import dv_processing as dv

    rec = dv.io.MonoCameraRecording(str(path))
    imu, trig = [], 0
    while rec.isImuStreamAvailable() and rec.isRunning():
        b = rec.getNextImuBatch()
        if b is None:
            break
        imu.extend(
            (s.timestamp, s.accelerometerX, s.accelerometerY, s.accelerometerZ,
             s.gyroscopeX, s.gyroscopeY, s.gyroscopeZ) for s in b
        )
    rec.resetSequentialRead()
    while rec.isTriggerStreamAvailable() and rec.isRunning():
        b = rec.getNextTriggerBatch()
        if b is None:
            break
        trig += len(b)
    return np.array(imu, dtype=np.float64).reshape(-1, 7), trig


def evstream_info(path: Path) -> dict:
    import json

    proc = subprocess.run([str(ev.BIN), "info", str(path), "--json"], capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(proc.stderr)
    return json.loads(proc.stdout)


def check_aedat4(path: Path, tmp: Path) -> bool:
    import dv_processing as dv

    print(f"{path.name}")
    mine = ours(path, tmp)
    ok = True
    dv_events, _ = ev.read_aedat4_events(path)
    ok &= report("evstream", "dv-processing", compare(mine, dv_events), len(mine))
    ok &= report("evstream", "faery", compare(mine, faery_aedat(path)), len(mine))
    imu, trig = dv_imu_triggers(path)
    info = evstream_info(path)
    same = info["imu_samples"] == len(imu) and info["triggers"] == trig
    print(f"  IMU samples / triggers           evstream {info['imu_samples']} / {info['triggers']}, "
          f"dv-processing {len(imu)} / {trig}: {'equal' if same else 'DIFFERENT'}")
    ok &= same
    # evstream's writer, read by dv-processing (each compression; the last, LZ4, is kept).
    for comp in ("zstd", "none", "lz4"):
        written = tmp / (path.stem + f".evstream.{comp}.aedat4")
        subprocess.run([str(ev.BIN), "convert", str(path), str(written), "--quiet", "--compression", comp],
                       check=True, capture_output=True)
        back, _ = ev.read_aedat4_events(written)
        ok &= report(f"evstream-written AEDAT4 ({comp})", "dv-processing", compare(back, dv_events), len(back))
    imu_back, _ = dv_imu_triggers(written)
    if len(imu):
        same = imu_back.shape == imu.shape and np.array_equal(imu_back[:, 0], imu[:, 0])
        err = float(np.max(np.abs(imu_back[:, 1:] - imu[:, 1:]))) if same else float("nan")
        scale = float(np.max(np.abs(imu[:, 1:]))) or 1.0
        good = same and err <= 1e-6 * scale
        print(f"  evstream-written IMU             read by dv-processing: {len(imu_back)} samples, "
              f"max |diff| {err:.2e} (g, deg/s): {'equal to f32 precision' if good else 'DIFFERENT'}")
        ok &= good
    # A Zstd copy written by dv-processing, decoded by evstream.
    zpath = tmp / (path.stem + ".zstd.aedat4")
    res = (346, 260) if dv_events is None else None
    rec = dv.io.MonoCameraRecording(str(path))
    r = rec.getEventResolution()
    cfg = dv.io.MonoCameraWriter.EventOnlyConfig("zstd", (int(r[0]), int(r[1])))
    cfg.compression = dv.CompressionType.ZSTD
    w = dv.io.MonoCameraWriter(str(zpath), cfg)
    while rec.isRunning():
        b = rec.getNextEventBatch()
        if b is not None:
            w.writeEvents(b)
    del w
    del res
    ok &= report("evstream on dv's Zstd copy", "dv-processing", compare(ours(zpath, tmp), dv_events),
                 len(dv_events))
    return ok


def faery_evt(path: Path, size) -> np.ndarray:
    import faery

    parts = [c["events"] for c in faery.evt.Decoder(path, size, None) if "events" in c]
    e = np.concatenate(parts) if parts else np.empty(0)
    return structured(e["t"], e["x"], e["y"], e["on"])


def expelliarmus_read(path: Path, encoding: str) -> np.ndarray:
    import expelliarmus

    a = expelliarmus.Wizard(encoding=encoding).read(str(path))
    return structured(a["t"], a["x"], a["y"], a["p"])


def explain_expelliarmus_evt3(mine: np.ndarray, exp: np.ndarray) -> None:
    n = min(len(mine), len(exp))
    d = exp["t"][:n].astype(np.int64) - mine["t"][:n].astype(np.int64)
    shifted = np.count_nonzero(d)
    vals, counts = np.unique(d, return_counts=True)
    top = ", ".join(f"{int(v)} us x{int(c)}" for v, c in sorted(zip(vals, counts), key=lambda z: -z[1])[:4])
    first = int(np.nonzero(d)[0][0]) if shifted else -1
    print(f"    expelliarmus timestamps differ on {shifted} of {n} events (offsets: {top}); x, y and p "
          f"are identical: {all(np.array_equal(mine[f][:n], exp[f][:n]) for f in ('x', 'y', 'p'))}")
    if first >= 0:
        t = int(mine["t"][first])
        print(f"    first at event {first}: evstream/faery t={t} (= {t >> 12}*4096 + {t & 4095}), "
              f"expelliarmus t={int(exp['t'][first])}: the TIME_LOW wrap at a TIME_HIGH boundary "
              f"counted as a second period (spec: the sensor's next TIME_HIGH is the increment)")


def check_raw(path: Path, tmp: Path) -> bool:
    header = path.read_bytes()[:4096]
    evt3 = b"evt 3" in header or b"EVT3" in header
    encoding = "evt3" if evt3 else "evt2"
    info = evstream_info(path)
    w, h = (int(v) for v in info["sensor"].split("x"))
    print(f"{path.name} ({'EVT 3.0' if evt3 else 'EVT 2.0'}, {w}x{h} {info['sensor_source']})")
    mine = ours(path, tmp)
    fa = faery_evt(path, (w, h))
    ex = expelliarmus_read(path, encoding)
    ok = report("evstream", "faery", compare(mine, fa), len(mine))
    d = compare(mine, ex)
    if evt3:
        report("evstream", "expelliarmus", d, len(mine))
        if d is not None:
            explain_expelliarmus_evt3(mine, ex)
            print(f"  faery vs expelliarmus            "
                  f"{'equal' if compare(fa, ex) is None else 'DIFFERENT'} (the references disagree; "
                  f"the specification sides with faery)")
    else:
        ok &= report("evstream", "expelliarmus", d, len(mine))
        # evstream's EVT 2.0 writer, read by both.
        written = tmp / (path.stem + ".evstream.raw")
        subprocess.run([str(ev.BIN), "convert", str(path), str(written), "--quiet"], check=True,
                   capture_output=True)
        ok &= report("evstream-written EVT 2.0", "faery", compare(faery_evt(written, (w, h)), mine), len(mine))
        ok &= report("evstream-written EVT 2.0", "expelliarmus",
                     compare(expelliarmus_read(written, "evt2"), mine), len(mine))
        ok &= check_dat(mine, (w, h), tmp)
    return ok


def check_dat(events: np.ndarray, size, tmp: Path) -> bool:
    import faery

    path = tmp / "from_evt2.dat"
    packet = np.empty(len(events), dtype=[("t", "<u8"), ("x", "<u2"), ("y", "<u2"), ("payload", "u1")])
    packet["t"], packet["x"], packet["y"], packet["payload"] = events["t"], events["x"], events["y"], events["p"]
    with faery.dat.Encoder(path, "dat2", "cd", False, size) as enc:
        enc.write(packet)
    print(f"{path.name} (DAT 2 written by faery from the EVT 2.0 events)")
    mine = ours(path, tmp)
    parts = list(faery.dat.Decoder(path, None, None))
    fa = np.concatenate(parts) if parts else np.empty(0)
    fa = structured(fa["t"], fa["x"], fa["y"], fa["payload"] != 0 if "payload" in fa.dtype.names else fa["on"])
    ok = report("evstream", "faery", compare(mine, fa), len(mine))
    ok &= report("evstream", "expelliarmus", compare(mine, expelliarmus_read(path, "dat")), len(mine))
    ok &= report("evstream", "original events", compare(mine, events), len(mine))
    return ok


def main() -> int:
    if not ev.shared_available():
        print(f"skipped: {ev.SHARED} is absent (the shared recordings are not part of the repository)")
        return 0
    ev.build_release()
    ok = True
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        for path in sorted((ev.SHARED / "aedat4").glob("*.aedat4")):
            ok &= check_aedat4(path, tmp)
        for path in sorted((ev.SHARED / "prophesee").glob("*.raw")):
            ok &= check_raw(path, tmp)
    print("\nall spec-decided comparisons equal" if ok else "\nSOME COMPARISONS DIFFER")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
