"""TrajectorySource: the desired trajectories I-III (eq. 22-24) as an FMI 2.0 co-simulation FMU.

Built from the same code as the master's Python block
(``rover_models.trajectories.Trajectory``), with the same semantics: after
initialization the outputs are p_d, p_d', p_d'' at the start time; after
``do_step(t, h)`` they are at t + h.  No inputs, no states beyond the time.
With it, Figure 3 is three FMUs and runs in any FMI master.
"""
from pythonfmu import DefaultExperiment

from rover_fmi import OUTPUT, PARAMETER, TableSlave, Var
from rover_models.trajectories import PATH_CODES, Trajectory

_SOURCE = ("path", "time_scale")


class TrajectorySource(TableSlave):
    author = "rover-cosim"
    description = ("Desired trajectories I-III of Sharaf, Raheem, Majeed (eq. 22-24) with analytic "
                   "first and second derivatives, time-scaled: p_d(t) = P(t/time_scale)")
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=10.0, step_size=0.001)

    VARIABLES = (
        Var("path", PARAMETER, 1, None, "desired trajectory: 1 = I (circle), 2 = II, 3 = III (Lissajous)",
            integer=True, minimum=min(PATH_CODES), maximum=max(PATH_CODES)),
        Var("time_scale", PARAMETER, 1.0, None, "time scale s: p_d(t) = P(t/s); 1 is the paper as printed",
            minimum=0.0, exclusive=True),
        Var("x_d", OUTPUT, unit="m", description="desired x", initial_depends=_SOURCE),
        Var("y_d", OUTPUT, unit="m", description="desired y", initial_depends=_SOURCE),
        Var("xdot_d", OUTPUT, unit="m/s", description="desired x velocity", initial_depends=_SOURCE),
        Var("ydot_d", OUTPUT, unit="m/s", description="desired y velocity", initial_depends=_SOURCE),
        Var("xddot_d", OUTPUT, unit="m/s2", description="desired x acceleration", initial_depends=_SOURCE),
        Var("yddot_d", OUTPUT, unit="m/s2", description="desired y acceleration", initial_depends=_SOURCE),
    )

    def initialize(self):
        self._trajectory = Trajectory(PATH_CODES[self.path], self.time_scale)
        self._set(self._time)

    def _set(self, t):
        (self.x_d, self.y_d, self.xdot_d, self.ydot_d,
         self.xddot_d, self.yddot_d) = self._trajectory.evaluate(t)

    def step(self, t, h):
        self._set(t + h)
