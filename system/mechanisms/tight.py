"""A wheel limit below the path's need: the speed that keeps the path's turn rate (scenario tight).

With the outer wheel at v_max, keeping the path's turn rate omega_r leaves the
speed v = v_max - b |omega_r| / 2.
"""


def turn_limited_speed(v_max, b, omega_r):
    """The fastest speed that keeps the turn rate omega_r with the outer wheel at v_max: v_max - b |omega_r| / 2."""
    return v_max - 0.5 * b * abs(omega_r)
