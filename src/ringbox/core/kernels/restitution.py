"""The coefficient of restitution of an impact, for the collision kernel: one branch per law
of ``ringbox.core.collision_laws`` (the law packed as ``[code, params...]``; that module's
classes say what each parameter is and hold the same formulas in numpy)."""

import numba as nb

from ..collision_laws import BRIDGES, BRIDGES_EXPONENT, CONSTANT, POWER


@nb.njit(inline="always")
def _capped_power(vn, v_c, exponent, floor):
    """min(1, (|vn| / v_c)^-exponent), at least floor (|vn| > 0: the pair approaches)."""
    eps = min(1.0, (abs(vn) / v_c) ** -exponent)
    return max(eps, floor)


@nb.njit(inline="always")
def coefficient(law, vn):
    """epsilon for an impact of normal relative speed |vn| under ``law``."""
    if law[0] == CONSTANT:
        return law[1]
    if law[0] == BRIDGES:  # [code, v_c, floor]
        return _capped_power(vn, law[1], BRIDGES_EXPONENT, law[2])
    if law[0] == POWER:  # [code, v_c, exponent, floor]
        return _capped_power(vn, law[1], law[2], law[3])
    raise ValueError("unknown restitution law code")
