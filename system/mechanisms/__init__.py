"""Why the benchmark's numbers are what they are: each mechanism as a prediction from the parameters.

The benchmark (:mod:`rover_cosim.benchmark`) measures; this package
predicts, from the laws' equations and the scenario's parameters, the numbers
a mechanism implies, so that BENCHMARK.md can set one beside the other and
tests/test_mechanisms*.py can check that they agree.  Nothing here runs an
FMU: the predictions are closed forms, a discrete Lyapunov equation, or the
continuous-time error equations solved by an ODE solver.

Notation as in ``rover_models``: robot-frame errors e_x (along-track), e_y
(cross-track), e_theta = wrap(theta_r - theta); the path's speed v_r and turn
rate omega_r; h the communication step; b the wheel base.

One module per mechanism, each deriving it in its docstring:

=========================  =============================================================  ================
module                     mechanism                                                      scenario
=========================  =============================================================  ================
:mod:`.steering`           the integral controller's discrete steering loop               h5, h20
:mod:`.step_loss`          beyond the bound: the robot parked, the effort's swap bound    h20
:mod:`.integral_sampling`  its wheel states stepped once, then held: the sampling error   nominal, h5
:mod:`.hold_delay`         the sample-and-hold: the command h/2 late                      nominal
:mod:`.noise`              pose noise through the integral controller's loop: the jitter  noise
:mod:`.noise_drift`        the clamped wheel states under the noise: the lag's growth     noise
:mod:`.noise_laws`         pose noise through the other laws, with the clipped wheels     noise
:mod:`.noise_paths`        paths II and III as one reflected; sliding mode's integrals    noise
:mod:`.anti_windup`        the sliding mode's earlier anti-windup, stuck off its layer    noise
:mod:`.bias`               a pose bias: where each law keeps the measured pose            bias
:mod:`.bias_start`         the bias as a step at the first step: effort, tube times       bias
:mod:`.mismatch`           a wheel the integral controller does not know is slow          mismatch
:mod:`.mismatch_laws`      the other laws on the mismatched plant                         mismatch
:mod:`.mismatch_tube`      when each mismatched run last leaves the 1 cm tube             mismatch
:mod:`.tight`              a wheel limit below the path's need                            tight
:mod:`.tight_laws`         the laws that clip each wheel: where the turn goes             tight
:mod:`.tight_paths`        the limit on a stretch only: the lost distance, the catch-up   tight
:mod:`.tight_integral`     the integral controller, its outer wheel clamped, on path I    tight
:mod:`.offset`             a start off the path: exp(-k_p t)                              offset
:mod:`.offset_start`       the start with the wheel limit out of reach                    offset
:mod:`.efforts`            the wheel effort of the offset start and of the pose noise     offset, noise
:mod:`.held_pose`          a pose held while the reference moves on                       odometry
:mod:`.odometry_rms`       the odometry's lead and counts: the RMS errors and ratios      odometry
:mod:`.motors`             the tracks' holds as a disturbance: what retuning does         dynamic
:mod:`.retune_holds`       the holds freed by the loop: retuned errors, holds a lap       dynamic
:mod:`.hold_efforts`       the holds' efforts: the freed tracks catching their commands   dynamic
:mod:`.currents`           the motor current: running, at breakaway, each law's peak      dynamic
:mod:`.stick_slip`         the law's loop with the tracks' stick-slip, for the two above  dynamic
:mod:`.odometry_motors`    the odometry on the motors: lag, voltage, holds                dynamic-odometry
:mod:`.odometry_holds`     one reversal closed loop with the odometry: holds a lap        dynamic-odometry
:mod:`.odometry_voltage`   the voltage's peak: the sawtooth's top, the counts, the start  dynamic-odometry
:mod:`.odometry_currents`  the retuned laws' peak currents: the loop with the counts      dynamic-odometry
:mod:`.slip`               skid-steer slip: the loop through the sprockets alone          slip
=========================  =============================================================  ================

:mod:`.laws` holds what they share: the path's reference and the laws'
continuous-time commands.  The names of the first modules are re-exported here
(older code and BENCHMARK.md name them so); import the others from their module.
"""
from .anti_windup import sliding_mode_stuck_error
from .bias import bias_error, bias_offset
from .held_pose import held_pose_limit_levels, held_pose_limit_share, held_pose_ramp, held_pose_saturation
from .hold_delay import hold_delay_error
from .laws import LAWS, circle_rates
from .mismatch import mismatch_error
from .noise import heading_noise, wheel_jitter, wheel_jitter_continuous
from .offset import decay_time
from .steering import max_stable_step, stable_omega_n_h, steering_matrix, steering_roots
from .tight import turn_limited_speed

__all__ = ["LAWS", "bias_error", "bias_offset", "circle_rates", "decay_time", "heading_noise", "held_pose_limit_levels",
           "held_pose_limit_share", "held_pose_ramp", "held_pose_saturation", "hold_delay_error", "max_stable_step",
           "mismatch_error", "sliding_mode_stuck_error", "stable_omega_n_h", "steering_matrix", "steering_roots",
           "turn_limited_speed", "wheel_jitter", "wheel_jitter_continuous"]
