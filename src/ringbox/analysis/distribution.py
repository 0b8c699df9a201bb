"""Shape of the velocity distribution: Gaussianity, the velocity ellipse and its revolution
(Figs. 8b, 8c, 9).

In the non-structured case (tau = 0.3) the distribution of vx is Gaussian (Kolmogorov-Smirnov
probabilities 0.64, 0.38, 0.41, Fig. 9); in the structured case (tau = 1.2) it is far from it
(8e-13 to 6e-70, Fig. 8c), and the scatter of (vx, vy + 1.5 x) is a bar that revolves clockwise
with a period of about 1.3 t_K (Fig. 8b). All velocities here are peculiar ones
(``ringbox.core.box.peculiar``).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy import stats


def ks_gaussian(vx) -> float:
    """Kolmogorov-Smirnov probability that vx / <vx^2>^(1/2) is drawn from N(0, 1) (Figs. 8c, 9).

    As in the paper's cumulative plots, the sample is scaled by its own rms about zero,
    sqrt(mean(vx^2)) (the instantaneous <vx^2>^(1/2)), not by its standard deviation about its
    mean, and compared with the standard normal by ``scipy.stats.kstest`` (two-sided, exact
    or asymptotic as scipy chooses). Since the scale is estimated from the same sample the
    test is conservative (Lilliefors): a true Gaussian gives probabilities somewhat above
    uniform, which is harmless for the paper's contrast of ~0.4 against ~1e-13 and below.
    """
    vx = np.asarray(vx, dtype=float).ravel()
    if len(vx) < 2:
        raise ValueError("need at least 2 velocities")
    rms = np.sqrt(np.mean(vx * vx))
    if rms == 0:
        raise ValueError("all velocities are zero")
    return float(stats.kstest(vx / rms, "norm").pvalue)


class Ellipse(NamedTuple):
    angle: float  # major axis angle in degrees, counterclockwise from +vx towards +vy, (-90, 90]
    axis_ratio: float  # major / minor axis, >= 1


def velocity_ellipse(u_x, u_y) -> Ellipse:
    """Major-axis direction and axis ratio of the (vx, vy + 1.5 x) scatter (Fig. 8b).

    From the eigenvectors of the 2 x 2 covariance matrix of (u_x, u_y) (about the sample mean).
    ``angle`` is that of the major axis in the (u_x, u_y) plane as the paper plots it: degrees
    counterclockwise from the +u_x axis towards +u_y, in (-90, 90] (an axis has no head, so it
    is defined mod 180). ``axis_ratio`` = sqrt(lambda_max / lambda_min) = major / minor, >= 1
    (inf for a degenerate scatter): for points on or filling an ellipse the second moments go
    as the squared semi-axes, so a free epicycle's velocity ellipse (Eq. 11: vx = e sin,
    u_y = e cos / 2) gives 2 and angle 0.
    Returns ``Ellipse(angle, axis_ratio)``.
    """
    u_x = np.asarray(u_x, dtype=float).ravel()
    u_y = np.asarray(u_y, dtype=float).ravel()
    if u_x.shape != u_y.shape or len(u_x) < 2:
        raise ValueError("u_x and u_y must be equal-length arrays of at least 2 values")
    cov = np.cov(u_x, u_y)
    evals, evecs = np.linalg.eigh(cov)  # ascending
    vx_, vy_ = evecs[:, 1]
    angle = float(np.degrees(np.arctan2(vy_, vx_)))
    if angle <= -90.0:
        angle += 180.0
    elif angle > 90.0:
        angle -= 180.0
    lo = max(float(evals[0]), 0.0)
    ratio = float(np.sqrt(evals[1] / lo)) if lo > 0 else float("inf")
    return Ellipse(angle, ratio)


def ellipse_revolution_period(times, angles) -> float:
    """Revolution period of the velocity ellipse's major axis (Fig. 8b), signed.

    ``angles`` (degrees, as from ``velocity_ellipse``) are known only mod 180, so they are
    unwrapped with period 180 (the axis must turn by less than 90 degrees between samples), and
    a least-squares line gives the turning rate omega (degrees per unit of t). The period is
    the time for the axis to turn by a full 360 degrees, 360 / omega: this is the paper's
    definition (its bar looks alike at 8.91, 9.55 and 10.19 t_K, i.e. it turns by 180 degrees
    in 0.64 t_K, and it quotes a period of 1.3 t_K, twice the <vx^2>^(1/2) oscillation
    period). For free epicycles (Eq. 11) it is one orbit, 2 pi. The sign is the sense of
    rotation in the (vx, vy + 1.5 x) plane: positive counterclockwise, negative clockwise (the
    paper's bar, and free epicycles, revolve clockwise: negative). Returns inf when the axis
    does not turn (by more than 1e-9 degrees over the series).
    """
    times = np.asarray(times, dtype=float).ravel()
    angles = np.asarray(angles, dtype=float).ravel()
    if times.shape != angles.shape or len(times) < 2:
        raise ValueError("times and angles must be equal-length arrays of at least 2 values")
    unwrapped = np.unwrap(angles, period=180.0)
    slope = float(np.polyfit(times, unwrapped, 1)[0])
    if abs(slope) * (times.max() - times.min()) < 1e-9:  # turned by less than 1e-9 degrees
        return float("inf")
    return 360.0 / slope
