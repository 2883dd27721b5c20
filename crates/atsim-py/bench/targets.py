"""Measures the Python package's performance targets (release builds; medians).

    python crates/atsim-py/bench/targets.py [--atsim target/release/atsim]

Prints one line per target: the Python call against `atsim bench` on the same run, the parallel
speed-ups of simulate_many and the threads sweep, and a 1000-run Dask sweep against the threads
sweep. The machine's load changes these figures: run it when the machine is quiet.
"""

import argparse
import json
import os
import statistics
import subprocess
import tempfile
import time

import numpy as np

import atsim


def median_time(f, runs):
    f()  # warm-up
    ts = []
    for _ in range(runs):
        t0 = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def bench_cli(exe, args, runs):
    out = subprocess.run([exe, "bench", *args, "--runs", str(runs), "--json"], capture_output=True, text=True, check=True)
    return json.loads(out.stdout)["median_s"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--atsim", default="target/release/atsim")
    ap.add_argument("--runs", type=int, default=15)
    a = ap.parse_args()
    exe = a.atsim

    # 1. compact on UDDS: Python call vs atsim bench (interleaved, medians).
    car = atsim.Vehicle.preset("compact")
    py, rs = [], []
    for _ in range(3):
        rs.append(bench_cli(exe, ["--preset", "compact", "--cycle", "udds"], a.runs))
        py.append(median_time(lambda: atsim.simulate(car, cycle="udds"), a.runs))
    rs_m, py_m = statistics.median(rs), statistics.median(py)
    print(f"compact/udds: atsim bench {rs_m * 1e3:.2f} ms, atsim.simulate {py_m * 1e3:.2f} ms: "
          f"{(py_m / rs_m - 1) * 100:+.1f} %")

    # 2. The 30 s benchmark run: benchmark_model vs atsim bench on the same inputs.
    times = np.array([0.0, 5, 10, 15, 20, 25, 30])
    throttle = np.array([60.0, 55, 40, 100, 100, 30, 30])
    brake = np.array([0.0, 0, 0, 0, 0, 150, 150])
    pts = lambda v, s=1.0: ", ".join(f"[{float(t)!r}, {float(x * s)!r}]" for t, x in zip(times, v))
    with tempfile.NamedTemporaryFile("w", suffix=".toml", delete=False) as f:
        f.write(f"duration_s = 30.0\n[throttle_pct]\ninterpolation = \"previous\"\npoints = [{pts(throttle)}]\n"
                f"[brake_nm]\ninterpolation = \"previous\"\npoints = [{pts(brake, 1.3558179483314004)}]\n")
        scen = f.name
    py, rs = [], []
    for _ in range(3):
        rs.append(bench_cli(exe, ["--preset", "sldemo", "--scenario", scen], 200))
        py.append(median_time(lambda: atsim.benchmark_model(times, throttle, brake), 200))
    os.unlink(scen)
    rs_m, py_m = statistics.median(rs), statistics.median(py)
    print(f"benchmark 30 s: atsim bench {rs_m * 1e6:.0f} us, atsim.benchmark_model {py_m * 1e6:.0f} us: "
          f"{(py_m - rs_m) * 1e6:+.1f} us per call")

    # 3. simulate_many and the threads sweep on 1 and 2 threads.
    jobs = [{"vehicle": car, "cycle": "udds", "duration": 400}] * 8
    t1 = median_time(lambda: atsim.simulate_many(jobs, threads=1), 3)
    t2 = median_time(lambda: atsim.simulate_many(jobs, threads=2), 3)
    print(f"simulate_many 8 x compact/udds[0,400 s]: 1 thread {t1:.2f} s, 2 threads {t2:.2f} s: {t1 / t2:.2f}x")
    variants = [{"vehicle.mass_kg": 1000.0 + 10 * i} for i in range(16)]
    t1 = median_time(lambda: atsim.sweep(car, variants, [{"cycle": "udds", "duration": 200}], threads=1, progress=False), 3)
    t2 = median_time(lambda: atsim.sweep(car, variants, [{"cycle": "udds", "duration": 200}], threads=2, progress=False), 3)
    print(f"threads sweep 16 x compact/udds[0,200 s]: 1 thread {t1:.2f} s, 2 threads {t2:.2f} s: {t1 / t2:.2f}x")

    # 4. A 1000-run sweep: Dask on a 2-worker LocalCluster (processes) vs threads.
    import distributed

    variants = [{"vehicle.mass_kg": 1200.0 + i} for i in range(1000)]
    cases = [{"maneuver": "passing"}]
    sl = atsim.Vehicle.preset("seed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
        with distributed.Client(cl) as client:
            td = median_time(lambda: atsim.sweep(sl, variants, cases, backend="dask", client=client, progress=False), 3)
    tt = median_time(lambda: atsim.sweep(sl, variants, cases, threads=2, progress=False), 3)
    print(f"1000-run sweep (seed/passing 30 s): threads {tt:.2f} s, dask 2 workers {td:.2f} s: {td / tt:.2f}x")


if __name__ == "__main__":
    main()
