"""The coefficient of restitution of an impact, for the collision kernel: one branch per law
of ``ringbox.core.collision_laws`` (the law packed as ``[code, params...]``)."""

import numba as nb

from ..collision_laws import CONSTANT


@nb.njit(inline="always")
def coefficient(law, vn):
    """epsilon for an impact of normal relative speed |vn| under ``law``."""
    if law[0] == CONSTANT:
        return law[1]
    raise ValueError("unknown restitution law code")
