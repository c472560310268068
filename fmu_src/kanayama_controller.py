"""KanayamaController: Kanayama et al. (1990) tracking law as a swap-in FMI 2.0 co-simulation FMU.

Same ports as IntegralController (inputs x_d ... yddot_d, x, y, theta; outputs
v_L_cmd, v_R_cmd, theta_des, z1, z2), so a diagram swaps one for the other by
changing the FMU path only.

The law is static, but the FMU samples and holds it: ``do_step(t, h)`` evaluates
it from the inputs held at t, and the wheel commands it outputs are that sample
until the next step.  So the commands depend on the FMU's state only (no direct
feed-through, declared in the model description) exactly like the integral
controller's, and a Gauss-Seidel master that steps the controller first hands
the plant the command computed from the pose at t.  Before the first step the
commands are the parameters v_L0, v_R0.  Maths: ``rover_models.kanayama``.
"""
from pythonfmu import DefaultExperiment

from rover_fmi import (CONTROLLER_INPUTS, CONTROLLER_POSE, CONTROLLER_REFERENCE, OUTPUT, PARAMETER,
                       TableSlave, Var)
from rover_models import kanayama, kinematics

_POSE = CONTROLLER_POSE
_REFERENCE = CONTROLLER_REFERENCE


class KanayamaController(TableSlave):
    author = "rover-cosim"
    description = ("Kanayama et al. 1990 stable tracking controller (the paper's ref. [2]), "
                   "sampled and held over each communication step")
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=10.0, step_size=0.001)

    VARIABLES = (
        Var("K_x", PARAMETER, kanayama.K_X, "1/s", "gain on the along-track error e_x (Kanayama 1990: 10 1/s)",
            minimum=0.0),
        Var("K_y", PARAMETER, kanayama.K_Y, "1/m2",
            "gain on the cross-track error e_y (Kanayama 1990: 6.4e-3 1/cm2 = 64 1/m2)", minimum=0.0),
        Var("K_theta", PARAMETER, kanayama.K_THETA, "1/m",
            "gain on the heading error; 2*sqrt(K_y) is critical damping (Kanayama 1990: 16 1/m)", minimum=0.0),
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
        Var("e_x", OUTPUT, unit="m", description="along-track error in the robot frame",
            depends=("x_d", "y_d", "xdot_d", "ydot_d") + _POSE),
        Var("e_y", OUTPUT, unit="m", description="cross-track error in the robot frame",
            depends=("x_d", "y_d", "xdot_d", "ydot_d") + _POSE),
        Var("e_theta", OUTPUT, unit="rad", description="heading error wrap(theta_r - theta)",
            depends=("xdot_d", "ydot_d", "theta")),
    )

    def initialize(self):
        self.v_L_cmd = kinematics.saturate(self.v_L0, self.v_max)
        self.v_R_cmd = kinematics.saturate(self.v_R0, self.v_max)

    def _law(self):
        return kanayama.wheel_commands(
            self.x, self.y, self.theta, self.x_d, self.y_d, self.xdot_d, self.ydot_d, self.xddot_d,
            self.yddot_d, self.K_x, self.K_y, self.K_theta, self.b, self.v_max)

    def step(self, t, h):
        self.v_L_cmd, self.v_R_cmd = self._law()[:2]

    # Diagnostics, computed on demand from the current inputs.
    @property
    def theta_des(self):
        return kanayama.reference_posture(self.xdot_d, self.ydot_d, self.xddot_d, self.yddot_d)[0]

    @property
    def z1(self):
        return self.x - self.x_d

    @property
    def z2(self):
        return self.y - self.y_d

    @property
    def e_x(self):
        return self._law()[3]

    @property
    def e_y(self):
        return self._law()[4]

    @property
    def e_theta(self):
        return self._law()[5]
