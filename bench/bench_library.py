"""Benchmark of a library build (not a test): wall time per thickness and for the whole
build, peak memory, and whether 1 worker x 2 threads or 2 workers x 1 thread pays.

    python bench/bench_library.py                          # coarse preset, 4 thicknesses
    python bench/bench_library.py --preset library --count 22 --layouts 2x1
    python bench/bench_library.py --library library/actuators.h5   # summarise a built file

Each layout ``WxT`` (W worker processes, T PARDISO/BLAS threads each) builds the same
thicknesses from scratch (fresh part files in a temporary folder). Timings depend on
what else runs on the machine; say which machine and load when quoting them.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def _layout(text: str) -> tuple[int, int]:
    w, t = text.lower().split("x")
    return int(w), int(t)


def summarise_file(path) -> None:
    from actuator_fe.constants import V0_M3
    from actuator_fe.library import read_library

    lib = read_library(path)
    print(f"{path}: {lib.thickness_m.size} thicknesses, preset {lib.attrs.get('mesh', {}).get('preset')}, "
          f"{Path(path).stat().st_size / 1e3:.0f} kB")
    print(f"{'t [mm]':>8} {'dofs':>7} {'points':>6} {'dV_max':>7} {'wall [s]':>8} {'RSS [MiB]':>9}  stop")
    walls = []
    for c in lib.raw:
        m = c.meta
        walls.append(float(m.get("wall_time_s", np.nan)))
        dv, _, _ = c.valid_points()
        print(f"{c.thickness_m * 1e3:8.4f} {m.get('n_dofs', 0):7d} {c.volume_change_m3.size:6d} "
              f"{dv[-1] / V0_M3:7.4f} {walls[-1]:8.1f} {m.get('peak_rss_MiB', np.nan):9.0f}  {c.stop_reason}")
    print(f"sum of task wall times {np.nansum(walls):.1f} s, max {np.nanmax(walls):.1f} s "
          f"(build wall time ~ sum / workers when the workers are busy)")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", default="coarse")
    ap.add_argument("--count", type=int, default=4, help="thicknesses evenly spaced over [1.5, 4] mm")
    ap.add_argument("--thickness", type=float, nargs="+", metavar="T_MM")
    ap.add_argument("--layouts", nargs="+", default=["1x2", "2x1"], help="WORKERSxTHREADS layouts to time")
    ap.add_argument("--max-dv", type=float, default=None,
                    help="stop each inflation at this dV = dv/v0 (default: the library setting)")
    ap.add_argument("--library", help="only summarise an existing library file")
    args = ap.parse_args(argv)
    if args.library:
        summarise_file(args.library)
        return 0
    from actuator_fe import build as B

    ts = ([t * 1e-3 for t in args.thickness] if args.thickness else B.default_thicknesses(args.count))
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} at start")
    results = {}
    for text in args.layouts:
        workers, threads = _layout(text)
        with tempfile.TemporaryDirectory(prefix="bench-library-") as tmp:
            settings = (B.library_settings(max_volume_change=args.max_dv) if args.max_dv
                        else B.library_settings())
            plan = B.plan_build(out=Path(tmp) / "lib.h5", thicknesses_m=ts, preset=args.preset,
                                settings=settings, command="bench/bench_library.py")
            t0 = time.perf_counter()
            report = B.run_build(plan, workers=workers, threads=threads, progress=True)
            wall = time.perf_counter() - t0
        print(f"\n== layout {workers} worker(s) x {threads} thread(s), preset {args.preset} ==")
        print(B.summary_table(report))
        results[text] = (wall, report)
    print("\nlayout     wall [s]  per thickness [s]  peak RSS [MiB]  failed")
    for text, (wall, report) in results.items():
        print(f"{text:8s} {wall:10.1f} {wall / len(ts):18.1f} {report.peak_rss_MiB:15.0f}  {len(report.failed)}")
    print(f"load average at end {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
