"""Sweep throughput (cases per second) locally and on a Dask LocalCluster, and what limits it.

Prints one table.  Every row runs the same sweep (path II, tracking guidance,
``--grid controller.k_p=...``, h = 1 ms) into a fresh output folder, so nothing
comes from the case cache.  Repetitions are interleaved (local rows with each
other, then Dask with local 1 again), so drift on a shared machine hits rows
alike; the median is reported.  Quote ratios from one
run, not absolute times.

    python benchmarks/bench_sweep.py [--cases N] [--stop-time T] [--repeat R]

Rows:
  local 1       workers=1: one worker process, FMUs loaded once
  local 2, all  a process pool of 2 and of every core (forked); pool start-up included
  dask 2        a 2-worker LocalCluster (processes, 1 thread each) started beforehand;
                FMU shipping (scatter) and task round trips included, cluster start-up not

Then the cost of one case split into FMU load (extract + dlopen + pythonfmu
import), instantiate/initialize/free, and stepping; the round trip of an empty
Dask task; the bytes a case sends back with and without its results (and the
time to write its CSV); the FMU bytes shipped to each Dask worker; and the
serial planning cost per case in the parent (prepare + hash).
"""
import argparse
import datetime
import json
import os
import pickle
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from rover_cosim.components import FMUCache, LoadedFMU
from rover_cosim.scenario import RunConfig, ensure_fmus, prepare, run_case
from rover_cosim.results import write_csv
from rover_cosim.sweep import plan, run_point, run_sweep

from ending import end   # benchmarks/ending.py, beside this script


_FIRST_LOAD = """
import sys, time
from rover_cosim.scenario import RunConfig, prepare
from rover_cosim.components import FMUCache
from rover_cosim.master import Master
from rover_cosim.scenario import diagram_for
case = prepare(RunConfig(path="II", stop_time=0.001, plant=sys.argv[1], controller=sys.argv[2]))
with FMUCache() as cache:
    started = time.perf_counter()
    for inst in ("plant", "controller"):
        cache.get(inst, case.fmus[inst])
    Master(diagram_for(case), cache=cache).run(0.001, 0.001)   # first instantiate imports the model modules
    first = time.perf_counter() - started
    started = time.perf_counter()
    Master(diagram_for(case), cache=cache).run(0.001, 0.001)
    again = time.perf_counter() - started
print(first - again)
"""


def _noop(x):
    return x


def _sweep_plan(fmus, cases, stop_time):
    base = RunConfig(path="II", stop_time=stop_time, plant=fmus["RoverPlant"], controller=fmus["IntegralController"])
    return plan(base, ["II"], {"controller.k_p": [0.25 * (i + 1) for i in range(cases)]})


def _timed(sweep_plan, scratch, **kw):
    out = Path(tempfile.mkdtemp(dir=scratch))
    started = time.perf_counter()
    summary = run_sweep(sweep_plan, out, progress=False, **kw)
    wall = time.perf_counter() - started
    assert all(r["status"] == "complete" for r in summary.rows), [r["reason"] for r in summary.rows]
    assert summary.computed == len(sweep_plan.points)
    cpu = sum(json.loads(f.read_text())["cpu_time_s"] for f in (out / "cache").glob("*.json"))
    shutil.rmtree(out)
    return wall, sum(r["wall_time_s"] for r in summary.rows), cpu


def breakdown(fmus, stop_time, repeat=5):
    """Seconds per case: FMU load, instantiate+initialize+terminate, stepping."""
    loads = []
    for _ in range(repeat):
        started = time.perf_counter()
        loaded = [LoadedFMU(fmus[n], label=n) for n in ("RoverPlant", "IntegralController")]
        loads.append(time.perf_counter() - started)
        for lf in loaded:
            lf.close()
    case = prepare(RunConfig(path="II", stop_time=stop_time, plant=fmus["RoverPlant"],
                             controller=fmus["IntegralController"]))
    totals, steps = [], []
    with FMUCache() as cache:
        run_case(case, cache=cache)          # load once
        for _ in range(repeat):
            started = time.perf_counter()
            result, _, _ = run_case(case, cache=cache)
            totals.append(time.perf_counter() - started)
            steps.append(result.wall_time)
    lean = pickle.dumps(run_point(case))
    outcome = run_point(case, keep_results=True)
    full = pickle.dumps(outcome)
    from rover_cosim.sweep import close_cache
    close_cache()
    with tempfile.TemporaryDirectory() as tmp:
        started = time.perf_counter()
        write_csv(Path(tmp) / "r.csv", outcome["columns"], outcome["data"])
        csv_write = time.perf_counter() - started
    # The first load in a fresh process also imports pythonfmu's side and the model modules.
    first = subprocess.run([sys.executable, "-c", _FIRST_LOAD, str(fmus["RoverPlant"]), str(fmus["IntegralController"])],
                           capture_output=True, text=True, check=True)
    # The sweep's own serial work in the parent: prepare + hash every case (done as the
    # points are read: the plan itself is lazy).
    started = time.perf_counter()
    big = _sweep_plan(fmus, 200, stop_time)
    prepared = list(big.points)
    plan_per_case = (time.perf_counter() - started) / len(prepared)
    return {"first_load": float(first.stdout.split()[-1]), "csv_write": csv_write, "plan": plan_per_case, "fmu_bytes": sum(Path(f).stat().st_size for f in fmus.values()),
            "load": statistics.median(loads), "setup": statistics.median(totals) - statistics.median(steps),
            "step": statistics.median(steps), "steps": result.steps, "bytes_lean": len(lean),
            "bytes_full": len(full)}


def dask_overhead(client, n=200):
    futures = client.map(_noop, range(n), pure=False)
    client.gather(futures)                   # warm up
    started = time.perf_counter()
    futures = client.map(_noop, range(n, 2 * n), pure=False)
    client.gather(futures)
    return (time.perf_counter() - started) / n


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", type=int, default=16)
    ap.add_argument("--stop-time", type=float, default=5.0, help="simulated seconds per case (default 5: 5000 steps)")
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args(argv)

    import logging
    from distributed import Client, LocalCluster
    logging.getLogger("distributed").setLevel(logging.ERROR)
    logging.getLogger("rover_cosim.fmu").setLevel(logging.CRITICAL + 1)

    scratch = Path(tempfile.mkdtemp(prefix="bench_sweep_"))
    try:
        fmus = ensure_fmus(scratch / "fmus")
        sweep_plan = _sweep_plan(fmus, args.cases, args.stop_time)
        cores = len(os.sched_getaffinity(0))
        rows = {"local 1": dict(workers=1), "local 2": dict(workers=2), f"local all ({cores})": dict(workers=cores)}
        width = {"local 1": 1, "local 2": 2, f"local all ({cores})": cores, "dask 2": 2}
        times = {name: [] for name in width}
        busy = {name: [] for name in width}
        share = {name: [] for name in width}

        def measure(name, **kw):
            wall, in_cases, cpu = _timed(sweep_plan, scratch, **kw)
            times[name].append(wall)
            busy[name].append(in_cases / (width[name] * wall))
            share[name].append(cpu / in_cases)

        # Local pools first: a live Dask client has threads, and the pool forks only without them.
        for _ in range(args.repeat):
            for name, kw in rows.items():
                measure(name, **kw)
        cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address=":0", silence_logs=logging.ERROR)
        client = Client(cluster)
        try:
            for _ in range(args.repeat):
                measure("dask 2", client=client)
                measure("local 1", workers=1)    # the baseline again, under the same load
            task = dask_overhead(client)
        finally:
            client.close()
            cluster.close()
        parts = breakdown(fmus, args.stop_time)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)

    print(f"# {platform.node()}: {os.cpu_count()} cores ({len(os.sched_getaffinity(0))} usable), "
          f"{platform.processor() or platform.machine()}, Python {platform.python_version()}, "
          f"{datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC")
    print(f"# {args.cases} cases of path II, {args.stop_time:g} s at h = 1 ms ({parts['steps']} steps) each; "
          f"median of {args.repeat} interleaved repetitions; shared machine: quote ratios")
    print(f"# command: python benchmarks/bench_sweep.py --cases {args.cases} --stop-time {args.stop_time:g} "
          f"--repeat {args.repeat}")
    base = statistics.median(times["local 1"])
    print(f"{'backend':<16} {'wall s':>8} {'cases/s':>8} {'vs local 1':>10} {'busy':>6} {'CPU':>6}")
    for name, ts in times.items():
        t = statistics.median(ts)
        print(f"{name:<16} {t:8.2f} {args.cases / t:8.2f} {base / t:9.2f}x {100 * statistics.median(busy[name]):5.0f}%"
              f" {100 * statistics.median(share[name]):5.0f}%")
    print("# busy: time the workers spent inside cases / (workers x wall time); the rest is start-up, "
          "scheduling and idle workers")
    print("# CPU: CPU time / wall time inside cases, i.e. the share of a core each worker got "
          "(below 100 % when other processes compete for the cores)")
    print()
    print("one case, in-process (median of 5):")
    print(f"  FMU load (extract + dlopen + import, both FMUs)  {1e3 * parts['load']:8.1f} ms   once per process")
    print(f"  the same, first in a fresh process (+ imports)   {1e3 * parts['first_load']:8.1f} ms   once per process")
    print(f"  instantiate + initialize + free                 {1e3 * parts['setup']:8.1f} ms   every case")
    print(f"  stepping ({parts['steps']} steps)                        {1e3 * parts['step']:8.1f} ms   "
          f"({1e6 * parts['step'] / parts['steps']:.1f} us per step)")
    print(f"  Dask round trip of an empty task (2 workers)    {1e3 * task:8.2f} ms")
    print(f"  outcome sent back: {parts['bytes_lean']} bytes (summary only), "
          f"{parts['bytes_full']} bytes with --keep-results ({1e3 * parts['csv_write']:.1f} ms to write its CSV)")
    print(f"  FMUs shipped once per Dask worker: {parts['fmu_bytes']} bytes (both)")
    print(f"  planning in the parent (prepare + hash), per case      {1e3 * parts['plan']:8.2f} ms")
    return 0


if __name__ == "__main__":
    end(main())   # without the teardown (benchmarks/ending.py)
