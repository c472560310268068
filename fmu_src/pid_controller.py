"""PIDController: PID tracking after Hazry et al. (2006), the paper's ref. [3], as an FMI 2.0 co-simulation FMU.

A standard form, not the authors' exact law (their equations were not found):
a PI loop on the along-track error for the speed and a PID loop on the
cross-track error for the turn rate, with feed-forward of the reference's speed
and turn rate, turned into wheel-speed commands.  Maths, gains and the
anti-windup scheme (conditional integration): ``rover_models.pid``.

Same ports as IntegralController and KanayamaController.  ``do_step(t, h)``
evaluates the law from the inputs held at t and the integrators at t, holds the
wheel commands over the step and advances the integrators by one explicit step,
so the commands depend on the FMU's state only (no direct feed-through,
declared).  Before the first step the commands are v_L0, v_R0 (clamped).
"""
from pythonfmu import DefaultExperiment

from rover_fmi import CONTROLLER_INPUTS, CONTROLLER_POSE, OUTPUT, PARAMETER, TableSlave, Var
from rover_models import kinematics, pid

_POSE = CONTROLLER_POSE
_ERRORS = ("x_d", "y_d", "xdot_d", "ydot_d") + _POSE


class PIDController(TableSlave):
    author = "rover-cosim"
    description = ("PID trajectory tracking with feed-forward and conditional-integration anti-windup "
                   "(a standard form after Hazry et al. 2006, the paper's ref. [3]), sampled and held")
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=10.0, step_size=0.001)

    VARIABLES = (
        Var("Kp_x", PARAMETER, pid.KP_X, "1/s", "along-track proportional gain (speed loop)", minimum=0.0),
        Var("Ki_x", PARAMETER, pid.KI_X, "1/s2",
            "along-track integral gain; Kp_x^2/4 is critical damping (default: double pole at -5 rad/s)",
            minimum=0.0),
        Var("Kp_y", PARAMETER, pid.KP_Y, "1/m2", "cross-track proportional gain, per metre travelled (steering loop)",
            minimum=0.0),
        Var("Ki_y", PARAMETER, pid.KI_Y, "1/m3",
            "cross-track integral gain, on the error integrated over distance (default: triple pole at -8 1/m)",
            minimum=0.0),
        Var("Kd_y", PARAMETER, pid.KD_Y, "1/m", "cross-track derivative gain, on sin(e_theta) = de_y/ds",
            minimum=0.0),
        Var("b", PARAMETER, kinematics.WHEEL_BASE, "m", "wheel base", minimum=0.0, exclusive=True),
        Var("v_max", PARAMETER, kinematics.V_MAX, "m/s", "wheel speed limit; commands are clamped to it",
            minimum=0.0, exclusive=True),
        Var("v_L0", PARAMETER, 0.0, "m/s", "left wheel command before the first step"),
        Var("v_R0", PARAMETER, 0.0, "m/s", "right wheel command before the first step"),
    ) + CONTROLLER_INPUTS + (
        Var("v_L_cmd", OUTPUT, unit="m/s", description="left wheel command, held over the step",
            initial_depends=("v_max", "v_L0")),
        Var("v_R_cmd", OUTPUT, unit="m/s", description="right wheel command, held over the step",
            initial_depends=("v_max", "v_R0")),
        Var("theta_des", OUTPUT, unit="rad", description="reference heading theta_r = atan2(ydot_d, xdot_d)",
            depends=("xdot_d", "ydot_d")),
        Var("z1", OUTPUT, unit="m", description="x error x - x_d (as the paper's eq. 9)", depends=("x", "x_d")),
        Var("z2", OUTPUT, unit="m", description="y error y - y_d (as the paper's eq. 9)", depends=("y", "y_d")),
        Var("e_x", OUTPUT, unit="m", description="along-track error in the robot frame", depends=_ERRORS),
        Var("e_y", OUTPUT, unit="m", description="cross-track error in the robot frame", depends=_ERRORS),
        Var("e_theta", OUTPUT, unit="rad", description="heading error wrap(theta_r - theta)",
            depends=("xdot_d", "ydot_d", "theta")),
        Var("xi_x", OUTPUT, unit="m.s", description="integral of e_x over time (state)"),
        Var("xi_y", OUTPUT, unit="m2", description="integral of e_y over the distance travelled by the reference (state)"),
    )

    def initialize(self):
        self.v_L_cmd = kinematics.saturate(self.v_L0, self.v_max)
        self.v_R_cmd = kinematics.saturate(self.v_R0, self.v_max)
        self.xi_x = self.xi_y = 0.0

    def step(self, t, h):
        self.v_L_cmd, self.v_R_cmd, self.xi_x, self.xi_y = pid.controller_step(
            self.x, self.y, self.theta, self.x_d, self.y_d, self.xdot_d, self.ydot_d, self.xddot_d,
            self.yddot_d, self.xi_x, self.xi_y, h,
            self.Kp_x, self.Ki_x, self.Kp_y, self.Ki_y, self.Kd_y, self.b, self.v_max)

    # Diagnostics, computed on demand from the current inputs.
    def _errors(self):
        return pid.errors(self.x, self.y, self.theta, self.x_d, self.y_d, self.xdot_d, self.ydot_d,
                          self.xddot_d, self.yddot_d)

    @property
    def theta_des(self):
        return self._errors()[0]

    @property
    def z1(self):
        return self.x - self.x_d

    @property
    def z2(self):
        return self.y - self.y_d

    @property
    def e_x(self):
        return self._errors()[1]

    @property
    def e_y(self):
        return self._errors()[2]

    @property
    def e_theta(self):
        return self._errors()[3]
