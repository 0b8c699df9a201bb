"""Figures of ring simulations, as PNG files.

Figures are built on ``matplotlib.figure.Figure`` directly, never through pyplot, so they need no
display, leave the global backend alone and are safe to make from worker threads.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.collections import EllipseCollection
from matplotlib.figure import Figure

T_ORBIT = 2.0 * np.pi  # one orbit in 1/Omega
SHEAR = 1.5  # the shear flow vy = -SHEAR x (Omega = 1)
DPI = 150
_PARTICLE_COLOR = "#1b2a41"


def _images_face_on(pos, lx, ly, r_p, t):
    """x, y of the particles plus the images that complete circles cut by the box's edges.

    Across the radial edges an image is sheared by 1.5 lx t in y, so those are drawn only when
    t is known; the azimuthal edges are plainly periodic.
    """
    x, y = pos[:, 0], pos[:, 1]
    xs, ys = [x], [y]
    if t is not None:
        for side in (1, -1):
            near = side * x > lx / 2 - r_p
            xs.append(x[near] - side * lx)
            ys.append(y[near] + side * SHEAR * lx * t)
    x, y = np.concatenate(xs), np.concatenate(ys)
    y = (y + ly / 2) % ly - ly / 2
    near_top, near_bottom = y > ly / 2 - r_p, y < -ly / 2 + r_p
    x = np.concatenate([x, x[near_top], x[near_bottom]])
    y = np.concatenate([y, y[near_top] - ly, y[near_bottom] + ly])
    return np.column_stack([x, y])


def _circles(ax, offsets, r_p, **style):
    """Circles of true radius r_p in data units (a scatter's marker size ignores the zoom)."""
    circles = EllipseCollection(
        2 * r_p, 2 * r_p, 0.0, units="xy", offsets=offsets, offset_transform=ax.transData,
        edgecolors="none", **style,
    )
    ax.add_collection(circles, autolim=False)


def plot_snapshot(pos, lx, ly, r_p, path, *, t=None, title=None) -> Path:
    """Face-on (x radial, y azimuthal) and edge-on (x, z) views of one state, like Fig. 2.

    Every particle is a disc of its true radius; t is in 1/Omega and shown in orbits.
    """
    pos = np.asarray(pos, dtype=float)
    path = Path(path)
    z = pos[:, 2]
    z_half = max(10 * r_p, float(np.abs(z).max(initial=0.0)) + r_p)

    # Both panels share the x scale at equal aspect, so the layout is fixed in inches here: a
    # layout engine would pad the gap between them with the slack the aspect constraint leaves.
    width = min(6.0, 9.0 * lx / ly)  # inches of the panels; tall boxes are kept under 9 in
    face_h, edge_h = width * ly / lx, width * 2 * z_half / lx
    left, right, bottom, gap = 0.75, 0.2, 0.55, 0.12
    top = 0.45 if title is None else 0.7
    fig_w, fig_h = left + width + right, bottom + edge_h + gap + face_h + top
    fig = Figure(figsize=(fig_w, fig_h))
    edge = fig.add_axes((left / fig_w, bottom / fig_h, width / fig_w, edge_h / fig_h))
    face = fig.add_axes(
        (left / fig_w, (bottom + edge_h + gap) / fig_h, width / fig_w, face_h / fig_h),
        sharex=edge,
    )
    _circles(face, _images_face_on(pos, lx, ly, r_p, t), r_p, facecolors=_PARTICLE_COLOR)
    face.set(xlim=(-lx / 2, lx / 2), ylim=(-ly / 2, ly / 2), ylabel=r"$y\ [r_h]$")
    # Edge-on, particles pile up along the line of sight: translucency shows the density.
    near = np.abs(pos[:, 0]) > lx / 2 - r_p
    x_images = np.concatenate([pos[:, 0], pos[near, 0] - np.sign(pos[near, 0]) * lx])
    z_images = np.concatenate([z, z[near]])
    _circles(edge, np.column_stack([x_images, z_images]), r_p,
             facecolors=_PARTICLE_COLOR, alpha=0.25)
    edge.set(ylim=(-z_half, z_half), xlabel=r"$x\ [r_h]$", ylabel=r"$z\ [r_h]$")
    for ax in (face, edge):
        ax.set_aspect("equal")
        ax.tick_params(direction="in", top=True, right=True)
    face.tick_params(labelbottom=False)

    heading = f"N = {len(pos):,}"
    if t is not None:
        heading = f"t = {t / T_ORBIT:.2f} orbits,  " + heading
    face.set_title(heading if title is None else f"{title}\n{heading}", fontsize="medium")
    fig.savefig(path, dpi=DPI)
    return path


def plot_timeseries(t, vx_rms, path, *, vy_rms=None, vz_rms=None) -> Path:
    """Velocity dispersions against time in orbits, like Fig. 4 (t in 1/Omega)."""
    path = Path(path)
    orbits = np.asarray(t, dtype=float) / T_ORBIT
    fig = Figure(figsize=(6.0, 3.6), layout="constrained")
    ax = fig.subplots()
    for series, axis in ((vx_rms, "x"), (vy_rms, "y"), (vz_rms, "z")):
        if series is not None:
            ax.plot(orbits, series, lw=1.2, label=rf"$\langle v_{axis}^2\rangle^{{1/2}}$")
    ax.set(xlabel=r"$t\ [T_K]$", ylabel=r"velocity dispersion $[r_h\Omega]$")
    ax.set_xlim(orbits.min(initial=0.0), orbits.max(initial=1.0))
    ax.set_ylim(bottom=0)
    ax.tick_params(direction="in", top=True, right=True)
    ax.legend(frameon=False)
    fig.savefig(path, dpi=DPI)
    return path
