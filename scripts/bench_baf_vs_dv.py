#!/usr/bin/env python3
"""Times evstream's BAF (criterion bench `baf`) and dv-processing's BackgroundActivityNoiseFilter
on the same two streams, in one run, and reports both throughputs and their ratio.

    pip install dv-processing numpy
    python3 scripts/bench_baf_vs_dv.py [--dv-runs 9]

Streams (both built identically to benches/common/mod.rs):
- real_shapes_5m: the bundled ECD shapes_rotation slice (DAVIS240C) repeated with shifted
  timestamps (copy k shifted by k · (span + 1 ms)) to 5 M events;
- synthetic_346x260: `evstream sim edges --sensor 346x260 --duration-ms 2000 --noise-hz 1 --seed 1`.

dv is timed as accept(store) + generateEvents() on the whole stream (store built beforehand,
outside the timing), median of --dv-runs runs, measured before and after the Rust bench so that
both see the same machine state. evstream is the criterion median (packets of 4096 events). Both
outputs are also compared event for event.
"""

from __future__ import annotations

import argparse
import datetime
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import evstream_py as ev  # noqa: E402


def dv_baf(sensor):
    import dv_processing as dv

    return dv.noise.BackgroundActivityNoiseFilter(sensor, datetime.timedelta(microseconds=2000))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dv-runs", type=int, default=9)
    args = ap.parse_args()
    ev.require_dv()
    ev.build_release()
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        streams = ev.bench_streams(tmp)
        stores = {}
        for name, (events, sensor) in streams.items():
            print(f"{name}: {len(events)} events; building the dv store ...", flush=True)
            stores[name] = ev.to_dv_store(events)

        def time_dv(name, sensor):
            return ev.time_dv_filter(lambda: dv_baf(sensor), stores[name], args.dv_runs, clock=time.perf_counter)

        dv_times = {name: [] for name in streams}
        for name, (events, sensor) in streams.items():
            t, out = time_dv(name, sensor)
            dv_times[name] += t
            # Same events out: evstream's CLI on the same stream.
            inp, outp = tmp / "in.txt", tmp / "out.txt"
            ev.write_ecd(inp, events)
            ev.run_evstream(inp, sensor, "baf", outp)
            ours, theirs = ev.read_ecd(outp), ev.from_dv_store(out)
            same = ev.same_events(ours, theirs)
            print(f"{name}: evstream keeps {len(ours)}, dv keeps {len(theirs)}: {'identical' if same else 'DIFFERENT'}")
        print("running cargo bench --bench baf ...", flush=True)
        subprocess.run(["cargo", "bench", "--quiet", "--bench", "baf"], cwd=ev.ROOT, check=True,
                       stdout=subprocess.DEVNULL)
        for name, (events, sensor) in streams.items():
            dv_times[name] += time_dv(name, sensor)[0]
        results = {}
        print(f"\n{'stream':<20} {'events':>9} {'dv-processing':>15} {'evstream':>12} {'ratio':>7}")
        for name, (events, _) in streams.items():
            dv_s = statistics.median(dv_times[name])
            rs_s = ev.criterion_median_s("baf", name)
            n = len(events)
            results[name] = {"events": n, "dv_mev_s": n / dv_s / 1e6, "evstream_mev_s": n / rs_s / 1e6,
                             "ratio": dv_s / rs_s, "dv_runs": len(dv_times[name])}
            r = results[name]
            print(f"{name:<20} {n:>9} {r['dv_mev_s']:>10.1f} Mev/s {r['evstream_mev_s']:>7.1f} Mev/s {r['ratio']:>6.2f}x")
        out = ev.ROOT / "target" / "bench_baf_vs_dv.json"
        out.write_text(json.dumps(results, indent=2) + "\n")
        print(f"\nwritten to {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
