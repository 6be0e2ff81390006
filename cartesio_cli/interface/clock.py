"""Control time: instants closer than :data:`TIME_EPSILON` are the same one.

Control time is a sum of periods (``ticks * dt`` accumulated), which rounds in the last bits:
a target due at 1.0 s must start on the tick whose time reads 0.9999999999999998.
"""

TIME_EPSILON = 1e-12  # s; far below any period (1e-6 s at the fastest rate accepted)


def reached(time: float, instant: float) -> bool:
    """Whether control time ``time`` is at or past ``instant``."""
    return time + TIME_EPSILON >= instant
