"""The integral controller's discrete steering loop: its roots and the largest stable step (scenario h20).

The FMU advances the wheel states by one explicit step per communication step,
and the plant then turns the robot exactly with the new wheel speeds held.
Linearised about the path, with delta = theta - theta_des, W = (turn rate -
theta_des')/omega_n and a = omega_n h (eq. 17: b theta'' = u1 - u2 = 2 diff)::

    W_{k+1}     = (1 - 2 zeta a) W_k - a delta_k + a eps_k
    delta_{k+1} = delta_k + a W_{k+1}

where eps is the noise in the heading error the controller sees.  The
matrix M = [[1 - a^2, a (1 - 2 zeta a)], [-a, 1 - 2 zeta a]] has trace
2 - a^2 - 2 zeta a and determinant 1 - 2 zeta a.  Jury's conditions for a
2x2 map, |det| < 1 and 1 -/+ trace + det > 0, give 0 < a < 1/zeta and
a^2 + 4 zeta a - 4 < 0, the tighter of which (for zeta > 0) is::

    omega_n h < 2 (sqrt(1 + zeta^2) - zeta)        (1.041 at zeta = 0.7)

Beyond it a real root leaves the unit circle through -1: the heading error
changes sign at every step and grows by |lambda| per step.
"""
import math

import numpy as np


def steering_matrix(omega_n, zeta, h):
    """(M, g) of the linearised discrete steering loop, state (delta, W/omega_n), input the heading noise."""
    a = omega_n * h
    m = np.array([[1.0 - a * a, a * (1.0 - 2.0 * zeta * a)], [-a, 1.0 - 2.0 * zeta * a]])
    return m, np.array([a * a, a])


def steering_roots(omega_n, zeta, h):
    """The two roots of the discrete steering loop (per step), largest modulus first."""
    roots = np.linalg.eigvals(steering_matrix(omega_n, zeta, h)[0])
    return sorted(roots, key=lambda r: -abs(r))


def stable_omega_n_h(zeta):
    """The largest omega_n h for which the discrete steering loop is stable: 2 (sqrt(1 + zeta^2) - zeta)."""
    return 2.0 * (math.sqrt(1.0 + zeta * zeta) - zeta)


def max_stable_step(omega_n, zeta):
    """The largest stable communication step h, s: :func:`stable_omega_n_h` / omega_n."""
    return stable_omega_n_h(zeta) / omega_n
