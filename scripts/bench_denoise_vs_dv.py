#!/usr/bin/env python3
"""Times evstream's denoisers (criterion bench `denoise`) and dv-processing's
BackgroundActivityNoiseFilter and KNoiseFilter on the same two streams, in one run, and reports
the throughputs and the ratios the denoising issue sets targets for:

- evstream `baf` vs dv BackgroundActivityNoiseFilter (target >= 3x);
- evstream `stcf` vs dv KNoiseFilter (target >= 2x), and evstream `knoise` (dv's exact
  semantics) vs dv KNoiseFilter;
- evstream `femf8n` vs evstream `baf` (target: within 2x).

    pip install dv-processing numpy
    python3 scripts/bench_denoise_vs_dv.py [--dv-runs 9]

Streams (built identically to benches/common/mod.rs):
- real_shapes_5m: the bundled ECD shapes_rotation slice (DAVIS240C) repeated with shifted
  timestamps (copy k shifted by k * (span + 1 ms)) to 5 M events;
- synthetic_346x260: `evstream sim edges --sensor 346x260 --duration-ms 2000 --noise-hz 1 --seed 1`.

Both sides are timed in **thread CPU time**, because the machine these run on is shared (2 cores,
other work): wall time there mostly measures descheduling. dv is timed as accept(store) +
generateEvents() on the whole stream with time.thread_time() (dv's filters run in the calling
thread; store built and filter constructed outside the timing), median of --dv-runs runs,
measured before and after the Rust bench so that both see the same machine state. evstream is
the criterion median of `cargo bench --bench denoise`, which measures thread CPU time too
(packets of 4096 events, filter construction and flush included). The outputs of dv's filters
and evstream's `baf` / `knoise` are also compared event for event.
"""

from __future__ import annotations

import argparse
import datetime
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import evstream_py as ev  # noqa: E402

DV_FILTERS = {
    # dv filter -> (constructor, evstream stage with the same semantics)
    "BackgroundActivityNoiseFilter": (
        lambda dv, sensor: dv.noise.BackgroundActivityNoiseFilter(sensor, datetime.timedelta(microseconds=2000)),
        "baf",
    ),
    "KNoiseFilter": (
        lambda dv, sensor: dv.noise.KNoiseFilter(sensor, datetime.timedelta(microseconds=1000)),
        "knoise",
    ),
}


def time_dv(name: str, store, sensor, runs: int) -> tuple[list[float], object]:
    import dv_processing as dv

    make = DV_FILTERS[name][0]
    return ev.time_dv_filter(lambda: make(dv, sensor), store, runs)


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
        dv_times = {(s, f): [] for s in streams for f in DV_FILTERS}
        for stream, (events, sensor) in streams.items():
            inp = tmp / "in.txt"
            ev.write_ecd(inp, events)
            for filt, (_, stage) in DV_FILTERS.items():
                t, out = time_dv(filt, stores[stream], sensor, args.dv_runs)
                dv_times[(stream, filt)] += t
                outp = tmp / "out.txt"
                ev.run_evstream(inp, sensor, stage, outp)
                ours, theirs = ev.read_ecd(outp), ev.from_dv_store(out)
                same = ev.same_events(ours, theirs)
                print(f"{stream}: evstream {stage} keeps {len(ours)}, dv {filt} keeps {len(theirs)}: "
                      f"{'identical' if same else 'DIFFERENT'}", flush=True)
        print("running cargo bench --bench denoise ...", flush=True)
        subprocess.run(["cargo", "bench", "--quiet", "--bench", "denoise"], cwd=ev.ROOT, check=True,
                       stdout=subprocess.DEVNULL)
        for stream, (events, sensor) in streams.items():
            for filt in DV_FILTERS:
                t, _ = time_dv(filt, stores[stream], sensor, args.dv_runs)
                dv_times[(stream, filt)] += t
        results = {}
        for stream, (events, _) in streams.items():
            n = len(events)
            mev = lambda s: n / s / 1e6  # noqa: E731
            dv_baf = statistics.median(dv_times[(stream, "BackgroundActivityNoiseFilter")])
            dv_kn = statistics.median(dv_times[(stream, "KNoiseFilter")])
            ours = {stage: ev.criterion_median_s("denoise", stage, stream)
                    for stage in ["baf", "stcf", "knoise", "refractory", "hot_pixel", "femf8n", "femf8n_t37"]}
            r = {"events": n, "dv_runs": args.dv_runs * 2,
                 "dv_baf_mev_s": mev(dv_baf), "dv_knoise_mev_s": mev(dv_kn),
                 **{f"{k}_mev_s": mev(v) for k, v in ours.items()},
                 "baf_vs_dv_baf": dv_baf / ours["baf"],
                 "stcf_vs_dv_knoise": dv_kn / ours["stcf"],
                 "knoise_vs_dv_knoise": dv_kn / ours["knoise"],
                 "femf8n_time_over_baf": ours["femf8n"] / ours["baf"],
                 "femf8n_t37_time_over_baf": ours["femf8n_t37"] / ours["baf"]}
            results[stream] = r
        print(f"\n{'stream':<20} {'what':<34} {'throughput':>14} {'ratio':>8}")
        for stream, r in results.items():
            rows = [
                ("dv BackgroundActivityNoiseFilter", r["dv_baf_mev_s"], None),
                ("dv KNoiseFilter", r["dv_knoise_mev_s"], None),
                ("evstream baf (vs dv BAF)", r["baf_mev_s"], r["baf_vs_dv_baf"]),
                ("evstream stcf (vs dv KNoise)", r["stcf_mev_s"], r["stcf_vs_dv_knoise"]),
                ("evstream knoise (vs dv KNoise)", r["knoise_mev_s"], r["knoise_vs_dv_knoise"]),
                ("evstream refractory", r["refractory_mev_s"], None),
                ("evstream hot_pixel", r["hot_pixel_mev_s"], None),
                ("evstream femf8n (time / our baf)", r["femf8n_mev_s"], r["femf8n_time_over_baf"]),
                ("evstream femf8n T=37 (time / baf)", r["femf8n_t37_mev_s"], r["femf8n_t37_time_over_baf"]),
            ]
            for what, thr, ratio in rows:
                ratio_s = f"{ratio:7.2f}x" if ratio is not None else ""
                print(f"{stream:<20} {what:<34} {thr:>8.1f} Mev/s {ratio_s:>8}")
        out = ev.ROOT / "target" / "bench_denoise_vs_dv.json"
        out.write_text(json.dumps(results, indent=2) + "\n")
        print(f"\nwritten to {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
