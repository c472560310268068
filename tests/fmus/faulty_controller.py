"""A controller FMU that fails on purpose at t >= fail_time, for the reliability tests.

It has IntegralController's ports, drives both wheels at a constant speed, and
at ``fail_time``:

* mode 0: raises in do_step (pythonfmu returns fmi2Fatal);
* mode 1: returns False from do_step (fmi2Discard);
* mode 2: outputs NaN on v_L_cmd (the plant must refuse it);
* mode 3: logs a warning whose text holds printf conversions ("%s%s%s %n") and goes on
  (a host that reads the message as a format string crashes);
* mode 4: ends its process with os._exit(3);
* mode 5: crashes its process (reads address 0: SIGSEGV);
* mode 6: never returns from do_step (sleeps for ever);
* mode 7: kills its process with SIGKILL.

pythonfmu 0.7.0 cannot return fmi2Error from do_step: only OK, Discard (a falsy
return) and Fatal (an exception).  Each failure is logged before it happens.
"""
import ctypes
import math
import os
import signal
import time

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status

INPUTS = ("x_d", "y_d", "xdot_d", "ydot_d", "xddot_d", "yddot_d", "x", "y", "theta")


class FaultyController(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.mode = 0
        self.fail_time = 1.0
        self.register_variable(Integer("mode", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Real("fail_time", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        for name in INPUTS:
            setattr(self, name, 0.0)
            self.register_variable(Real(name, causality=Fmi2Causality.input))
        self.v_L_cmd = self.v_R_cmd = 0.1
        self._warned = False
        self.register_variable(Real("v_L_cmd", causality=Fmi2Causality.output))
        self.register_variable(Real("v_R_cmd", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        if current_time + step_size > self.fail_time + 1e-12:
            if self.mode == 0:
                self.log(f"deliberate exception at t = {current_time:g}", Fmi2Status.error)
                raise RuntimeError("deliberate")
            if self.mode == 1:
                self.log(f"deliberate discard at t = {current_time:g}", Fmi2Status.error)
                return False
            if self.mode == 2:
                self.v_L_cmd = math.nan
            if self.mode == 3 and not self._warned:
                self._warned = True
                self.log("bad %s%s%s value %n at t = 100%", Fmi2Status.warning)
            if self.mode == 4:
                os._exit(3)
            if self.mode == 5:
                ctypes.string_at(0)
            if self.mode == 6:
                while True:
                    time.sleep(60)
            if self.mode == 7:
                os.kill(os.getpid(), signal.SIGKILL)
        return True
