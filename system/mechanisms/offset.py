"""A start off the path: the integral controller's error decays as exp(-k_p t) (scenario offset).

When the inner loops follow it, the integral controller's guidance makes the
robot's velocity c = p_d' + k_p (p_d - p), so (p_d - p)' = -k_p (p_d - p): the
error decays as exp(-k_p t), from r1 to r2 in ln(r1/r2)/k_p.
"""
import math


def decay_time(k_p, ratio):
    """Time for an error decaying as exp(-k_p t) to fall by ``ratio``: ln(ratio) / k_p, s."""
    return math.log(ratio) / k_p
