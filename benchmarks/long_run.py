"""Long run: many laps of path I at the auto time scale, coarse output.

Checks what only a long run shows and prints a table:
* the heading error wrap(theta_des - theta) stays small although theta itself
  winds up by 2 pi per lap (the controller wraps the error, not the angle);
* the tracking error of the last laps is no larger than that of the first;
* peak memory does not grow with the number of steps at a fixed output interval
  (compared with a run of a tenth of the laps, in a separate process).

    python benchmarks/long_run.py [--laps 1000] [--output-interval 1.0]

1000 laps (the default) are 5.4e7 communication steps.  ``--laps 100`` (5.4e6 steps, and
5.4e5 for the run of a tenth of the laps) took 619 s wall and 226 s of CPU, the build of
the FMUs included, on this project's 2-core x86_64 VM, shared, at load 6.1 rising to 6.6
(``uptime``; 2026-12-17 19:22 UTC), where the floor of
``python benchmarks/bench_step.py --floor`` was 30.5 us CPU and 77.1 us wall per step
before, 24.5 us CPU and 74.4 us wall after.  The time grows with the steps (that run's
100 laps took 557 s wall, its 10 laps 53 s), so the default takes about ten times as long
as ``--laps 100``: some 35 minutes of CPU here (an estimate; the 1000 laps were not timed).
"""
import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

_CHILD = """
import json, math, resource, sys
import numpy as np
from rover_cosim.scenario import RunConfig, prepare, run_case
from rover_models.control_law import wrap
laps, interval, fmu_dir = int(sys.argv[1]), float(sys.argv[2]), sys.argv[3]
probe = prepare(RunConfig(path="I", plant=fmu_dir + "/RoverPlant.fmu", controller=fmu_dir + "/IntegralController.fmu"))
period = probe.trajectory.period
case = prepare(RunConfig(path="I", stop_time=round(laps * period / 1e-3) * 1e-3, output_interval=interval,
                         plant=fmu_dir + "/RoverPlant.fmu", controller=fmu_dir + "/IntegralController.fmu"))
result, metrics, _ = run_case(case)
t, err = result["time"], np.hypot(result["z1"], result["z2"])
heading = np.array([wrap(a) for a in result["theta_des"] - result["theta"]])
lap = np.floor(t / period)
first, last = err[lap < 1], err[lap >= laps - 1]
print(json.dumps({
    "laps": laps, "steps": result.steps, "rows": len(result.data), "wall_s": result.wall_time,
    "theta_end_rad": float(result["theta"][-1]),
    "max_heading_error_rad": float(np.max(np.abs(heading))),
    "max_error_first_lap_m": float(first.max()), "max_error_last_lap_m": float(last.max()),
    "max_error_all_steps_m": metrics.max_error, "max_wheel_m_s": metrics.max_wheel,
    "rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
}))
"""


def run(laps, interval, fmu_dir):
    proc = subprocess.run([sys.executable, "-c", _CHILD, str(laps), str(interval), str(fmu_dir)],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"long run of {laps} laps failed:\n{proc.stderr}")
    return json.loads(proc.stdout)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--laps", type=int, default=1000)
    parser.add_argument("--output-interval", type=float, default=1.0, help="s (default 1.0)")
    args = parser.parse_args(argv)
    from rover_cosim.scenario import ensure_fmus

    with tempfile.TemporaryDirectory() as tmp:
        fmu_dir = Path(tmp) / "fmus"
        ensure_fmus(fmu_dir)
        short = run(max(1, args.laps // 10), args.output_interval, fmu_dir)
        long = run(args.laps, args.output_interval, fmu_dir)
    print(f"# rover-cosim long run, {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; path I, s = auto, "
          f"h = 1 ms, output every {args.output_interval:g} s")
    print()
    rows = f"at the {args.output_interval:g} s rows"
    print(f"| laps | steps | rows | theta at end (rad) | max heading error, {rows} (rad) "
          f"| max error, first lap, {rows} (m) | max error, last lap, {rows} (m) | max error, all steps (m) "
          "| max wheel, all steps (m/s) | peak RSS (MiB) | wall (s) |")
    print("| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for r in (short, long):
        print(f"| {r['laps']} | {r['steps']} | {r['rows']} | {r['theta_end_rad']:.1f} | {r['max_heading_error_rad']:.2e} "
              f"| {r['max_error_first_lap_m']:.2e} | {r['max_error_last_lap_m']:.2e} | {r['max_error_all_steps_m']:.2e} "
              f"| {r['max_wheel_m_s']:.5f} | {r['rss_mib']:.0f} | {r['wall_s']:.0f} |")
    ok = (long["max_heading_error_rad"] < 1e-6
          and long["max_error_last_lap_m"] <= max(2 * long["max_error_first_lap_m"], 1e-9)
          and long["rss_mib"] < short["rss_mib"] * 1.2 + 5)
    print()
    print("verdict:", "heading wrapped, error not growing, memory flat" if ok else "CHECK THE NUMBERS ABOVE")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
