"""Run an OSP folder or an unpacked SSP in libcosim (libcosimpy) and print plant samples as JSON.

Used by the tests in a child process, so that a crash inside libcosim (it
aborts on some inputs, see docs/INTERFACE.md) cannot take pytest down.

    python tests/libcosim_runner.py osp|ssp PATH STEPS_PER_SAMPLE SAMPLES

Prints {"time_ns": [...], "x": [...], "y": [...], "theta": [...]}, one
sample after every STEPS_PER_SAMPLE steps.
"""
import json
import sys

from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimObserver import CosimObserver


def main(kind, path, steps_per_sample, samples):
    log_output_level(CosimLogLevel.ERROR)   # the default, debug, is very noisy
    if kind == "osp":
        execution = CosimExecution.from_osp_config_file(path)
    else:
        # Without an explicit step libcosim takes it from the SSD's
        # com.opensimulationplatform annotation (and crashes if there is none).
        execution = CosimExecution.from_ssp_file(path)
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    index = {info.name.decode(): info.index for info in execution.slave_infos()}
    plant = index["plant"]
    refs = {v.name.decode(): v.reference for v in execution.slave_variables(plant)}
    vrs = [refs["x"], refs["y"], refs["theta"]]
    out = {"time_ns": [], "x": [], "y": [], "theta": []}
    for k in range(samples):
        if not execution.step(steps_per_sample):
            raise SystemExit(f"libcosim step failed at sample {k}")
        x, y, theta = observer.last_real_values(plant, vrs)
        out["time_ns"].append(execution.status().current_time)
        out["x"].append(x)
        out["y"].append(y)
        out["theta"].append(theta)
    print(json.dumps(out))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]))
