"""How far fmusim's CVODE, integrating the model-exchange plant (RoverPlantME), lands from the exact arcs.

    python benchmarks/me_arc.py [--fmusim PATH] [--fmus DIR]

Prints one table: for each CVODE tolerance, the largest distance between the
model-exchange plant's position and the exact one, (1) for constant wheel
speeds 0.1 and 0.2 m/s over 20 s (a circle of radius v/omega), and (2) along
the commands of a recorded closed loop (path II from rest, h = 10 ms, 5 s, our
master with the FMI 3.0 co-simulation plant, whose arcs are exact), held over
each step; and the largest heading error of each.  The FMI 3.0 FMUs are those
in DIR (default: built with `rover-cosim build --fmi 3` into a temporary folder).
tests/test_fmi3_me.py asserts the same comparisons.
"""
import argparse
import csv
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from rover_cosim.scenario import RunConfig, prepare, run_case
from rover_models import kinematics

from ending import end   # benchmarks/ending.py, beside this script

TOLERANCES = (1e-4, 1e-6, 1e-8, 1e-10)


def fmusim(exe, fmu, folder, start, stop, interval, tolerance, inputs=None):
    out = Path(folder) / "me.csv"
    command = [exe, "--interface-type", "me", "--solver", "cvode", "--tolerance", repr(tolerance), "--stop-time",
               repr(stop), "--output-interval", repr(interval), "--output-file", str(out)]
    for name, value in start.items():
        command += ["--start-value", name, repr(float(value))]
    if inputs is not None:
        command += ["--input-file", str(inputs)]
    subprocess.run([*command, str(fmu)], check=True, capture_output=True, env={"PATH": "/usr/bin:/bin"})
    with open(out, newline="") as f:
        header, *rows = list(csv.reader(f))
    data = np.array([[float(x) for x in row] for row in rows])
    _, first = np.unique(data[:, 0], return_index=True)   # one row per time (fmusim repeats event times)
    data = data[first]
    return {name: data[:, i] for i, name in enumerate(header)}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fmusim", default=shutil.which("fmusim") or "fmusim", help="the fmusim executable")
    parser.add_argument("--fmus", type=Path, help="folder of the FMI 3.0 FMUs (default: built now)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        fmus = args.fmus
        if fmus is None:
            from rover_cosim_build import fmi3

            fmus = Path(tmp) / "fmus3"
            fmi3.build(fmus, ["RoverPlant", "IntegralController", "RoverPlantME"])
        me = fmus / "RoverPlantME.fmu"

        v, omega = kinematics.body_velocity(0.1, 0.2, kinematics.WHEEL_BASE)
        h, stop = 0.01, 5.0
        case = prepare(RunConfig(path="II", plant=fmus / "RoverPlant.fmu", controller=fmus / "IntegralController.fmu",
                                 stop_time=stop, step=h, output_interval=h, start="rest"))
        r, _, _ = run_case(case)
        commands = Path(tmp) / "commands.csv"
        with open(commands, "w") as f:   # the row at t_k+1 holds the command over [t_k, t_k+1]
            f.write('"time","v_L_cmd","v_R_cmd"\n')
            for k in range(r.rows - 1):
                held = f"{float(r['v_L_cmd'][k + 1])!r},{float(r['v_R_cmd'][k + 1])!r}"
                f.write(f"{float(r['time'][k])!r},{held}\n{float(r['time'][k + 1])!r},{held}\n")
        start = {name: case.parameters["plant"][name] for name in ("x0", "y0", "theta0")}

        print(f"# fmusim --interface-type me --solver cvode on RoverPlantME ({os.path.basename(args.fmusim)}); "
              f"position error in m, heading error in rad")
        print()
        print("| tolerance | constant wheels, 20 s: position | heading | recorded loop, 5 s (500 commands): "
              "position | heading |")
        print("| ---: | ---: | ---: | ---: | ---: |")
        for tolerance in TOLERANCES:
            c = fmusim(args.fmusim, me, tmp, {"v_L_cmd": 0.1, "v_R_cmd": 0.2}, 20.0, 0.1, tolerance)
            t = c["time"]
            radius = v / omega
            pos_c = np.max(np.hypot(c["x"] - radius * np.sin(omega * t), c["y"] - radius * (1 - np.cos(omega * t))))
            head_c = np.max(np.abs(c["theta"] - omega * t))
            s = fmusim(args.fmusim, me, tmp, start, stop, h, tolerance, commands)
            pos_s = np.max(np.hypot(s["x"] - r["x"], s["y"] - r["y"]))
            head_s = np.max(np.abs(s["theta"] - r["theta"]))
            print(f"| {tolerance:g} | {pos_c:.2e} | {head_c:.1e} | {pos_s:.2e} | {head_s:.1e} |")


if __name__ == "__main__":
    main()
    end()   # without the teardown (benchmarks/ending.py)
