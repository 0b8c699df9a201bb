"""Figures of ring simulations.

Two layers, both returning a ``matplotlib.figure.Figure`` that the caller saves (``save``):

* ``figure_*(run, ...)`` take a run file opened with ``ringbox.open_run``, read and analyse what
  they need and draw one of the figures of ``ringbox plot``; ``FIGURES`` maps each kind to its
  function, all called alike: ``FIGURES[kind](run, index=-1, ids=None, t_min=None)``.
  ``write_movie`` writes the movie (an animated GIF) of a run.
* ``draw_*(arrays, ...)`` draw a figure from arrays already computed; the older ``plot_*(...,
  path)`` draw and save one as a PNG and return the path.

Figures are built on ``matplotlib.figure.Figure`` directly, never through pyplot, so they need no
display, leave the global backend alone and are safe to make from worker threads. matplotlib (and
the analysis) are imported on first use, so that the ``ringbox`` command can read ``FIGURES``
without them.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .core.units import T_ORBIT, particle_radius

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from .core.runfile import Run

DPI = 150
_PARTICLE_COLOR = "#1b2a41"

MAX_TRACK_SNAPSHOTS = 1000  # tracks use at most the last this many snapshots
TRACK_MAX_SPACING = T_ORBIT / 8  # coarser snapshots are unwrapped without the vx prediction
MAX_BULK_SNAPSHOTS = 200  # the bulk figure thins the snapshots to at most this many
MAX_MOVIE_FRAMES = 300  # and the movie to at most this many frames
# The edge-on panel of draw_snapshot is at most this many times as tall as the box is wide; a
# ring is a few particle radii thick (z_half of 10 r_p is 0.1-0.2 of a 60 r_h box), so only a
# state blown far out of the plane (slab_thickness 1e6, v_init 1e6) is ever squeezed.
EDGE_MAX_ASPECT = 1.0
# Formats ``ringbox plot -o`` may name: matplotlib's own, less pgf (it needs a TeX installation).
_UNWRITABLE_FORMATS = ("pgf",)


class CannotPlot(Exception):
    """This figure cannot be made from this run (it has no snapshots, too short a timeseries for
    a spectrum, ...); the message says why. ``ringbox plot --kind all`` skips such a figure."""


class PlotOptionError(ValueError):
    """An option asks for what the run does not hold: a snapshot index out of range, a particle
    id that is not in its snapshots. The message is a whole sentence; ``option`` names the
    parameter at fault ("index", "ids")."""

    def __init__(self, message: str, option: str):
        super().__init__(message)
        self.option = option


def _new_figure(**kwargs) -> Figure:
    from matplotlib.figure import Figure

    return Figure(**kwargs)


def figure_formats() -> set[str]:
    """The file suffixes (".png", ".pdf", ...) that ``save`` can write."""
    from matplotlib.backend_bases import FigureCanvasBase

    return {f".{k}" for k in FigureCanvasBase.get_supported_filetypes()
            if k not in _UNWRITABLE_FORMATS}


def save(fig: Figure, path) -> Path:
    """Write ``fig`` to ``path`` (a PNG at ``DPI`` dots per inch for a .png name); returns it."""
    path = Path(path)
    fig.savefig(path, dpi=DPI)
    return path


def _images_face_on(pos, lx, ly, r_p, t):
    """x, y of the particles plus the images that complete circles cut by the box's edges, and
    the radius of each (``r_p``: one radius, or the (N,) radii).

    Across the radial edges the images are the shearing box's (``ShearingBox.image``: the image
    at radial index k sits at x + k lx, y - k offset(t)), so those are drawn only when t is
    known; the azimuthal edges are plainly periodic (``ShearingBox.wrap_y``).
    """
    from .core.box import ShearingBox

    box = ShearingBox(lx, ly)
    xy = np.asarray(pos, dtype=float)[:, :2]
    r = np.broadcast_to(np.asarray(r_p, dtype=float), (len(xy),))
    parts, radii = [xy], [r]
    if t is not None:
        for k in (-1, 1):  # a circle cut by +lx/2 is completed from the image at -lx, and back
            near = -k * xy[:, 0] > lx / 2 - r
            parts.append(box.image(xy[near], k, t))
            radii.append(r[near])
    x, y = np.concatenate(parts).T
    r = np.concatenate(radii)
    y = box.wrap_y(y)
    near_top, near_bottom = y > ly / 2 - r, y < -ly / 2 + r
    x = np.concatenate([x, x[near_top], x[near_bottom]])
    y = np.concatenate([y, y[near_top] - ly, y[near_bottom] + ly])
    r = np.concatenate([r, r[near_top], r[near_bottom]])
    return np.column_stack([x, y]), r


def _circles(ax, offsets, r_p, **style):
    """Circles of true radius r_p (one, or one each) in data units (a scatter's marker size
    ignores the zoom)."""
    from matplotlib.collections import EllipseCollection

    d = 2 * np.broadcast_to(np.asarray(r_p, dtype=float), (len(offsets),))
    circles = EllipseCollection(
        d, d, 0.0, units="xy", offsets=offsets, offset_transform=ax.transData,
        edgecolors="none", **style,
    )
    ax.add_collection(circles, autolim=False)


def draw_snapshot(pos, lx, ly, r_p, *, t=None, title=None, unit=r"r_h") -> Figure:
    """Face-on (x radial, y azimuthal) and edge-on (x, z) views of one state, like Fig. 2.

    Every particle is a disc of its true radius (``r_p``: one radius, or the (N,) radii of a
    size distribution); lengths are in ``unit`` (the axis labels' name of it, TeX: r_h, or m
    for a run in SI, its lengths converted by the caller); t is in 1/Omega and shown in
    orbits. An edge-on
    view taller than ``EDGE_MAX_ASPECT`` times the box's width (a slab of 1e6 radii, velocities
    of 1e6: a true-scale panel would be millions of pixels tall) is squeezed to that height and
    drawn as dots, its z axis marked as not to scale. Particles with a non-finite position are
    left out, and counted in the heading.
    """
    pos = np.asarray(pos, dtype=float)
    finite = np.isfinite(pos).all(axis=1)
    n_all, pos = len(pos), pos[finite]
    radii = np.broadcast_to(np.asarray(r_p, dtype=float), (n_all,))[finite]
    r_max = float(radii.max(initial=0.0))
    z = pos[:, 2]
    z_half = max(10 * r_max, float(np.abs(z).max(initial=0.0)) + r_max)
    squeezed = 2 * z_half > EDGE_MAX_ASPECT * lx

    # Both panels share the x scale at equal aspect, so the layout is fixed in inches here: a
    # layout engine would pad the gap between them with the slack the aspect constraint leaves.
    width = min(6.0, 9.0 * lx / ly)  # inches of the panels; tall boxes are kept under 9 in
    face_h = width * ly / lx
    edge_h = width * (EDGE_MAX_ASPECT if squeezed else 2 * z_half / lx)
    left, right, bottom, gap = 0.75, 0.2, 0.55, 0.12
    top = 0.45 if title is None else 0.7
    fig_w, fig_h = left + width + right, bottom + edge_h + gap + face_h + top
    fig = _new_figure(figsize=(fig_w, fig_h))
    edge = fig.add_axes((left / fig_w, bottom / fig_h, width / fig_w, edge_h / fig_h))
    face = fig.add_axes(
        (left / fig_w, (bottom + edge_h + gap) / fig_h, width / fig_w, face_h / fig_h),
        sharex=edge,
    )
    _circles(face, *_images_face_on(pos, lx, ly, radii, t), facecolors=_PARTICLE_COLOR)
    face.set(xlim=(-lx / 2, lx / 2), ylim=(-ly / 2, ly / 2), ylabel=rf"$y\ [{unit}]$")
    # Edge-on, particles pile up along the line of sight: translucency shows the density.
    near = np.abs(pos[:, 0]) > lx / 2 - radii
    x_images = np.concatenate([pos[:, 0], pos[near, 0] - np.sign(pos[near, 0]) * lx])
    z_images = np.concatenate([z, z[near]])
    r_images = np.concatenate([radii, radii[near]])
    if squeezed:  # discs of true size would be flat lines here: dots instead
        edge.scatter(x_images, z_images, s=6.0, color=_PARTICLE_COLOR, alpha=0.5,
                     linewidths=0)
        # z of 1e5 r_h: a power of ten above the axis, so the labels fit the left margin
        edge.ticklabel_format(axis="y", style="sci", scilimits=(-3, 3))
    else:
        _circles(edge, np.column_stack([x_images, z_images]), r_images,
                 facecolors=_PARTICLE_COLOR, alpha=0.25)
    edge.set(ylim=(-z_half, z_half), xlabel=rf"$x\ [{unit}]$",
             ylabel=rf"$z\ [{unit}]$" + (" (not to scale)" if squeezed else ""))
    face.set_aspect("equal")
    if not squeezed:
        edge.set_aspect("equal")
    for ax in (face, edge):
        ax.tick_params(direction="in", top=True, right=True)
    face.tick_params(labelbottom=False)

    heading = f"N = {n_all:,}"
    if len(pos) < n_all:
        heading += f" ({n_all - len(pos):,} not finite, not drawn)"
    if t is not None:
        heading = f"t = {t / T_ORBIT:.2f} orbits,  " + heading
    face.set_title(heading if title is None else f"{title}\n{heading}", fontsize="medium")
    return fig


def draw_timeseries(t, vx_rms, *, vy_rms=None, vz_rms=None, t_min=None,
                    vx_mean=None, scale=None) -> Figure:
    """Velocity dispersions against time in orbits, like Fig. 4 (t in 1/Omega).

    ``t_min`` (1/Omega), when given, marks the start of the equilibrium average, and
    ``vx_mean`` the equilibrium vx_rms drawn from there on. With ``scale`` (a
    units.PhysicalScale) the velocities are drawn in mm/s and the orbits are labelled in hours
    too.
    """
    if scale is not None:
        mm_s = 1e3 * scale.velocity_unit
        vx_rms, vy_rms, vz_rms, vx_mean = (None if v is None else np.asarray(v) * mm_s
                                           for v in (vx_rms, vy_rms, vz_rms, vx_mean))
    orbits = np.asarray(t, dtype=float) / T_ORBIT
    fig = _new_figure(figsize=(6.0, 3.6), layout="constrained")
    ax = fig.subplots()
    for series, axis in ((vx_rms, "x"), (vy_rms, "y"), (vz_rms, "z")):
        if series is not None:
            ax.plot(orbits, series, lw=1.2, label=rf"$\langle v_{axis}^2\rangle^{{1/2}}$")
    if t_min is not None:
        ax.axvline(t_min / T_ORBIT, color="0.5", ls=":", lw=1.0)
        if vx_mean is not None:
            ax.plot([t_min / T_ORBIT, orbits.max(initial=0.0)], [vx_mean, vx_mean], color="k",
                    ls="--", lw=1.0, label=f"mean $v_x$ after {t_min / T_ORBIT:.3g} orbits: "
                    f"{vx_mean:.3g}")
    ax.set(xlabel=r"$t\ [T_K]$", ylabel=r"velocity dispersion $[r_h\Omega]$")
    if scale is not None:
        hours = scale.orbit_s / 3600.0
        ax.set(xlabel=rf"$t\ [T_K = {hours:.3g}\ \mathrm{{h}}]$",
               ylabel=r"velocity dispersion $[\mathrm{mm\,s^{-1}}]$")
    ax.set_xlim(orbits.min(initial=0.0), orbits.max(initial=1.0))
    ax.set_ylim(bottom=0)
    ax.tick_params(direction="in", top=True, right=True)
    ax.legend(frameon=False)
    return fig


def draw_viscosity(t, parts: dict, *, heating=None, dissipation=None, overlap_work=None,
                   t_min=None, means: dict | None = None) -> Figure:
    """The viscosity's parts against time in orbits (t in 1/Omega; ``parts`` name -> series in
    r_h^2 Omega, e.g. nu_trans, nu_coll, nu_grav, nu_total) and, below, the energy budget per
    unit mass (r_h^2 Omega^3): the viscous heating plus overlap removal's work against the
    impacts' dissipation, which a steady state balances. ``t_min`` (1/Omega) marks the start
    of the equilibrium averages, ``means`` (name -> mean after it) label the curves."""
    orbits = np.asarray(t, dtype=float) / T_ORBIT
    budget = heating is not None and dissipation is not None
    fig = _new_figure(figsize=(6.0, 5.4 if budget else 3.4), layout="constrained")
    axes = np.atleast_1d(fig.subplots(2 if budget else 1, 1, sharex=True))
    means = means or {}
    for (name, series), ls in zip(parts.items(), (*_LINE_STYLES, "-"), strict=False):
        label = rf"$\nu_{{\mathrm{{{name.removeprefix('nu_')}}}}}$"
        if means.get(name) is not None:
            label += f" (mean {means[name]:.3g})"
        axes[0].plot(orbits, series, lw=1.2 if name != "nu_total" else 1.6, ls=ls,
                     color="k" if name == "nu_total" else None, label=label)
    axes[0].axhline(0.0, color="0.7", lw=0.6)
    axes[0].set(ylabel=r"kinematic viscosity $[r_h^2\Omega]$")
    if budget:
        ow = np.zeros_like(np.asarray(heating)) if overlap_work is None else overlap_work
        axes[1].plot(orbits, np.asarray(heating) + ow, lw=1.2,
                     label=r"heating $\frac{3}{2}\Omega P_{xy}/\Sigma$ + overlap work")
        axes[1].plot(orbits, dissipation, lw=1.2, ls="--", label="collisional dissipation")
        axes[1].set(ylabel=r"energy rate $[r_h^2\Omega^3]$")
        axes[1].set_ylim(bottom=min(0.0, *axes[1].get_ylim()))
    for ax in axes:
        if t_min is not None:
            ax.axvline(t_min / T_ORBIT, color="0.5", ls=":", lw=1.0)
        ax.legend(frameon=False, fontsize="small")
    axes[-1].set(xlabel=r"$t\ [T_K]$")
    axes[-1].set_xlim(orbits.min(initial=0.0), orbits.max(initial=1.0))
    _ticks_in(axes)
    return fig


# --- the paper's analysis figures (Figs. 6, 8, 11, 13, 14) -----------------------------------
# Each function takes arrays (computed by ringbox.analysis, as the figure_* functions below and
# ringbox.paper.summary do) and draws one figure, which it returns.

_LINE_STYLES = ("-", "--", "-.", ":")
_MARKERS = ("o", "^", "x", "s", "d")


def _ticks_in(ax_or_axes) -> None:
    for ax in np.atleast_1d(ax_or_axes):
        ax.tick_params(direction="in", top=True, right=True)


def _orbits_label(t) -> str:
    return f"t = {t / T_ORBIT:.2f} orbits"


def draw_spectrum(period, power, *, peak=None, peak_err=None, candidate=None,
                  significance=None, power_fraction=None, title=None) -> Figure:
    """Power spectrum of vx_rms(t) against period in orbits, like Fig. 6, the peak marked.

    ``period`` (t_K) and ``power`` as ``analysis.power_spectrum(..., return_period=True)``
    gives them (period converted to orbits); ``peak`` and ``peak_err`` in t_K (None: no
    regular oscillation); ``candidate`` (t_K), ``significance`` and ``power_fraction`` as
    ``analysis.peak_period`` returns them: the most significant peak, shown dotted when it is
    not a regular oscillation.
    """
    from .analysis.spectrum import MIN_POWER_FRACTION, SIGNIFICANCE_THRESHOLD

    period = np.asarray(period, dtype=float)
    power = np.asarray(power, dtype=float)
    keep = (power > 0) & np.isfinite(period)
    fig = _new_figure(figsize=(6.0, 3.8), layout="constrained")
    ax = fig.subplots()
    ax.loglog(period[keep], power[keep], lw=1.0, color=_PARTICLE_COLOR)
    stats = []
    if significance is not None:
        stats.append(f"{significance:,.0f} x red-noise background")
    if power_fraction is not None:
        stats.append(f"{100 * power_fraction:.0f}% of the variance")
    if peak is not None:
        label = f"peak {peak:.3g}"
        if peak_err is not None:
            label += rf" $\pm$ {peak_err:.2g}"
        label += r" $T_K$"
        if stats:
            label += "\n" + ", ".join(stats)
        ax.axvline(peak, color="C3", ls="--", lw=1.0, label=label)
        if peak_err is not None:
            ax.axvspan(max(peak - peak_err, period[keep].min(initial=peak)), peak + peak_err,
                       color="C3", alpha=0.15, lw=0)
        ax.legend(frameon=False, loc="lower right")
    else:
        note = "no regular oscillation"
        if candidate is not None:
            ax.axvline(candidate, color="0.5", ls=":", lw=1.0)
            note += f"\nstrongest peak {candidate:.3g} $T_K$"
            if stats:
                note += ": " + ", ".join(stats)
            note += (f"\n(needs > {SIGNIFICANCE_THRESHOLD:g} x and "
                     f">= {100 * MIN_POWER_FRACTION:.0f}%)")
        ax.text(0.02, 0.96, note, transform=ax.transAxes, va="top", fontsize="small")
    ax.set(xlabel=r"period $[T_K]$", ylabel=r"power of $\langle v_x^2\rangle^{1/2}$ "
           r"$[(r_h\Omega)^2/\Omega]$")
    if title:
        ax.set_title(title, fontsize="medium")
    _ticks_in(ax)
    return fig


def draw_velocity(u_x, u_y, *, angle=None, axis_ratio=None, t=None, title=None) -> Figure:
    """Scatter of the peculiar velocities (vx, vy + 1.5 x) of one snapshot, like Fig. 8b, with
    the major axis of the distribution (``angle`` in degrees from +vx towards +vy, as
    ``analysis.velocity_ellipse`` gives it) drawn through the mean. The heading gives the time
    (``t`` in 1/Omega) under ``title``, and N when there is no title (a run's title,
    ``run_title``, says N itself)."""
    u_x = np.asarray(u_x, dtype=float)
    u_y = np.asarray(u_y, dtype=float)
    fig = _new_figure(figsize=(5.2, 5.0), layout="constrained")
    ax = fig.subplots()
    alpha = float(np.clip(1000.0 / max(len(u_x), 1), 0.15, 0.8))
    ax.scatter(u_x, u_y, s=4, color=_PARTICLE_COLOR, alpha=alpha, lw=0)
    if angle is not None:
        a = np.radians(angle)
        d = np.array([np.cos(a), np.sin(a)])
        cx, cy = float(np.mean(u_x)), float(np.mean(u_y))
        spread = float(np.std((u_x - cx) * d[0] + (u_y - cy) * d[1]))
        half = 2.5 * spread
        label = f"major axis, {angle:.0f}°"
        if axis_ratio is not None and np.isfinite(axis_ratio):
            label += f", axis ratio {axis_ratio:.2f}"
        ax.plot([cx - half * d[0], cx + half * d[0]], [cy - half * d[1], cy + half * d[1]],
                color="C3", lw=2, label=label)
        ax.legend(frameon=False, loc="upper left")
    lim = 1.05 * float(max(np.abs(u_x).max(initial=1.0), np.abs(u_y).max(initial=1.0)))
    ax.set(xlim=(-lim, lim), ylim=(-lim, lim), xlabel=r"$v_x\ [r_h\Omega]$",
           ylabel=r"$v_y + 1.5x\ [r_h\Omega]$")
    ax.set_aspect("equal")
    ax.axhline(0, color="0.7", lw=0.5, zorder=0)
    ax.axvline(0, color="0.7", lw=0.5, zorder=0)
    # N only without a title: figure_velocity's, run_title, states it already
    heading = ",  ".join(x for x in (None if t is None else _orbits_label(t),
                                     f"N = {len(u_x):,}" if title is None else None) if x)
    ax.set_title(f"{title}\n{heading}" if title and heading else title or heading,
                 fontsize="medium")
    _ticks_in(ax)
    return fig


# the paper's three marked regions (Fig. 10: radius 5 r_h at (-34, 11), (10, 30), (23, 3) r_h
# in its 85.2 r_h box), as fractions of the box so they scale to any box
REGION_CENTRES = ((-34 / 85.2, 11 / 85.2), (10 / 85.2, 30 / 85.2), (23 / 85.2, 3 / 85.2))
REGION_RADIUS = 5.0  # r_h
_REGION_STYLE = (("^", "C0"), ("o", "C3"), ("s", "C2"))


def region_members(pos, lx, ly, centres=REGION_CENTRES, radius=REGION_RADIUS):
    """Boolean masks of the particles within ``radius`` (in x, y, periodic in y) of each centre
    (given as fractions of lx, ly), as marked in the paper's Fig. 10.

    The y separation is the shearing box's nearest image (``ShearingBox.displacement`` of the
    points' y alone, which picks no radial image); across the radial edges a region is not
    continued, as the paper's regions lie inside its box.
    """
    from .core.box import ShearingBox

    pos = np.asarray(pos, dtype=float)
    box = ShearingBox(lx, ly)
    along_y = np.zeros((len(pos), 3))
    along_y[:, 1] = pos[:, 1]
    still = np.zeros_like(along_y)
    masks = []
    for fx, fy in centres:
        dx = pos[:, 0] - fx * lx
        dy = box.displacement(np.array([0.0, fy * ly, 0.0]), along_y, still, still, 0.0)[0][:, 1]
        masks.append(dx * dx + dy * dy <= radius * radius)
    return masks


def draw_regions(pos, u, u_bulk, u_local, lx, ly, *, t=None, title=None) -> Figure:
    """Figs. 10 and 12: particles of three small regions of space marked in real space and in the
    (vx, vy + 1.5 x) velocity space, total, local and bulk. Neighbours that move coherently (the
    structured case) gather in the total and bulk velocity spaces and not in the local one."""
    pos = np.asarray(pos, dtype=float)
    masks = region_members(pos, lx, ly)
    fig = _new_figure(figsize=(13.0, 3.6), layout="constrained")
    axes = fig.subplots(1, 4)
    panels = [(pos[:, 0], pos[:, 1], "face-on", r"$x\ [r_h]$", r"$y\ [r_h]$")]
    for name, v in (("total", u), ("local", u_local), ("bulk", u_bulk)):
        panels.append((v[:, 0], v[:, 1], f"{name} velocity", r"$v_x\ [r_h\Omega]$",
                       r"$v_y + 1.5x\ [r_h\Omega]$"))
    lim = 1.05 * float(np.abs(u[:, :2]).max(initial=1.0))
    for k, (ax, (a, b, name, xl, yl)) in enumerate(zip(axes, panels, strict=True)):
        ax.scatter(a, b, s=1, color="0.6", lw=0, alpha=0.6)
        for mask, (marker, color) in zip(masks, _REGION_STYLE, strict=True):
            ax.scatter(a[mask], b[mask], s=14, marker=marker, color=color, lw=0)
        ax.set(xlabel=xl, ylabel=yl, title=name)
        if k == 0:
            ax.set(xlim=(-lx / 2, lx / 2), ylim=(-ly / 2, ly / 2))
        else:
            ax.set(xlim=(-lim, lim), ylim=(-lim, lim))
        ax.set_aspect("equal")
    heading = "marked regions (Figs. 10, 12)" if t is None else \
        f"marked regions (Figs. 10, 12), {_orbits_label(t)}"
    fig.suptitle(heading if title is None else f"{title}: {heading}", fontsize="medium")
    _ticks_in(axes)
    return fig


def draw_ks(samples, *, title=None) -> Figure:
    """Cumulative distributions of vx / <vx^2>^(1/2) against the Gaussian's, like Fig. 8c.

    ``samples`` is a list of ``(t, scaled_vx, probability)``: t in 1/Omega, the peculiar vx
    of a snapshot divided by its own rms, and its ``analysis.ks_gaussian`` probability.
    """
    from scipy.special import ndtr

    fig = _new_figure(figsize=(6.0, 4.2), layout="constrained")
    ax = fig.subplots()
    s = np.linspace(-4, 4, 400)
    ax.plot(s, ndtr(s), color="k", lw=1.5, label=r"Gaussian $(1 + \mathrm{erf}(s/\sqrt{2}))/2$")
    for k, (t, v, p) in enumerate(samples):
        v = np.sort(np.asarray(v, dtype=float))
        cum = np.arange(1, len(v) + 1) / len(v)
        ax.step(v, cum, where="post", ls=_LINE_STYLES[(k + 1) % 4], lw=1.2,
                label=f"{_orbits_label(t)}: $P_{{KS}}$ = {p:.3g}")
    ax.set(xlim=(-4, 4), ylim=(0, 1), xlabel=r"$s = v_x / \langle v_x^2\rangle^{1/2}$",
           ylabel="cumulative fraction")
    ax.legend(frameon=False, loc="upper left", fontsize="small")
    if title:
        ax.set_title(title, fontsize="medium")
    _ticks_in(ax)
    return fig


def draw_tracks(t, x, vx, ids, lx, *, title=None, note=None) -> Figure:
    """x(t) and vx(t) of a few particles, like Figs. 8d and 8e.

    ``t`` (T,) in 1/Omega, ``x`` and ``vx`` (T, k) with x already made continuous across the
    radial boundary (``analysis.unwrap_tracks``); the box's edges +-lx/2 are dotted. The vx
    tracks are shifted apart, each with its own dotted zero line (as in Fig. 8e).
    """
    orbits = np.asarray(t, dtype=float) / T_ORBIT
    x = np.asarray(x, dtype=float).reshape(len(orbits), -1)
    vx = np.asarray(vx, dtype=float).reshape(len(orbits), -1)
    fig = _new_figure(figsize=(6.4, 6.4), layout="constrained")
    ax_x, ax_v = fig.subplots(2, 1, sharex=True)
    marker = "o" if len(orbits) <= 60 else None
    for edge in (-lx / 2, lx / 2):
        ax_x.axhline(edge, color="0.5", ls=":", lw=1)
    shift = 2.2 * float(np.abs(vx).max(initial=1.0))
    for k, pid in enumerate(ids):
        style = dict(ls=_LINE_STYLES[k % 4], lw=1.2, marker=marker, ms=3, color=f"C{k}")
        ax_x.plot(orbits, x[:, k], label=f"id {pid}", **style)
        base = -k * shift
        ax_v.axhline(base, color="0.5", ls=":", lw=1)
        ax_v.plot(orbits, base + vx[:, k], **style)
    ax_x.set(ylabel=r"$x\ [r_h]$")
    ax_x.legend(frameon=False, fontsize="small", ncols=min(len(ids), 4), loc="best")
    ax_v.set(xlabel=r"$t\ [T_K]$",
             ylabel=rf"$v_x\ [r_h\Omega]$, shifted by {shift:.3g} each")
    heading = title or ""
    if note:
        heading = f"{heading}\n{note}" if heading else note
    if heading:
        ax_x.set_title(heading, fontsize="medium")
    _ticks_in((ax_x, ax_v))
    return fig


def draw_bulk(t, total, bulk, local, *, series_t=None, series_vx=None,
              title=None) -> Figure:
    """Bulk and local vx dispersions over the snapshots against the total, like Fig. 11.

    ``t`` (1/Omega) are the snapshots' times and ``total``, ``bulk``, ``local`` their
    ``vx_rms``, ``vx_bulk_rms``, ``vx_local_rms`` (``analysis.bulk_local_dispersions``);
    ``series_t``, ``series_vx`` the timeseries' vx_rms, drawn thin behind them.
    """
    orbits = np.asarray(t, dtype=float) / T_ORBIT
    fig = _new_figure(figsize=(6.0, 4.4), layout="constrained")
    ax = fig.subplots()
    if series_t is not None and series_vx is not None:
        ax.plot(np.asarray(series_t) / T_ORBIT, series_vx, color="0.75", lw=0.8,
                label=r"$\langle v_x^2\rangle^{1/2}$ (timeseries)")
    marker = "o" if len(orbits) <= 60 else None
    ax.plot(orbits, total, "-", color="k", lw=1.4, marker=marker, ms=3,
            label=r"$\langle v_x^2\rangle^{1/2}$ (snapshots)")
    ax.plot(orbits, bulk, "--", color="C0", lw=1.2, marker="^", ms=4,
            label=r"bulk $\langle v_{b,x}^2\rangle^{1/2}$")
    ax.plot(orbits, local, ":", color="C3", lw=1.6, marker=marker, ms=3,
            label=r"local $\langle v_{l,x}^2\rangle^{1/2}$")
    ax.set(xlabel=r"$t\ [T_K]$", ylabel=r"velocity dispersion $[r_h\Omega]$")
    ax.set_ylim(bottom=0)
    fig.legend(loc="outside lower center", ncols=2, frameon=False, fontsize="small")
    if title:
        ax.set_title(title, fontsize="medium")
    _ticks_in(ax)
    return fig


def _central_peak(r, profile, half_width):
    near = np.abs(r) <= half_width
    return float(r[near][np.argmax(profile[near])]) if np.any(near) else 0.0


def draw_correlation(r_edges, s_edges, corr, *, lambda_ob=None, pitch=None, t=None,
                     title=None) -> Figure:
    """The autocorrelation map Corr(r, s) as an image with contours (Fig. 13), and its cross
    sections at constant s, each shifted in r so its central crest is at r = 0 (Fig. 14),
    with +-lambda_ob marked. Arrays as ``analysis.autocorrelation_map`` returns them."""
    from scipy import ndimage

    r_edges = np.asarray(r_edges, dtype=float)
    s_edges = np.asarray(s_edges, dtype=float)
    corr = np.asarray(corr, dtype=float)
    rc = 0.5 * (r_edges[1:] + r_edges[:-1])
    sc = 0.5 * (s_edges[1:] + s_edges[:-1])
    lx, ly = r_edges[-1] - r_edges[0], s_edges[-1] - s_edges[0]
    width = 5.0 * min(1.6, lx / ly)
    fig = _new_figure(figsize=(width + 5.6, 5.4), layout="constrained")
    ax_map, ax_cut = fig.subplots(1, 2, width_ratios=(width, 5.0))
    # the pair-binding spike at the origin would swamp the colour scale: clip to percentiles
    lo, hi = np.percentile(corr, [1.0, 99.5])
    image = ax_map.pcolormesh(r_edges, s_edges, corr.T, cmap="viridis", vmin=lo, vmax=hi,
                              shading="flat", rasterized=True)
    smooth = ndimage.gaussian_filter(corr, 1.0, mode="wrap")
    levels = np.linspace(lo, hi, 7)[1:-1]
    ax_map.contour(rc, sc, smooth.T, levels=levels, colors="w", linewidths=0.6, alpha=0.8)
    fig.colorbar(image, ax=ax_map, shrink=0.85, label=r"$\overline{\mathrm{Corr}}(r, s)$")
    ax_map.set(xlabel=r"$r\ [r_h]$", ylabel=r"$s\ [r_h]$")
    ax_map.set_aspect("equal")
    heading = "autocorrelation of positions (Eq. 19)"
    if t is not None:
        heading = f"{_orbits_label(t)}: {heading}"
    ax_map.set_title(heading if title is None else f"{title}\n{heading}", fontsize="medium")

    # cross sections at a few constant s, each shifted so its central crest sits at r = 0
    reach = min(0.25 * ly, lambda_ob if lambda_ob is not None else 0.125 * ly)
    ds = sc[1] - sc[0] if len(sc) > 1 else 1.0
    j0 = int(np.argmin(np.abs(sc)))
    steps = sorted({int(round(v / ds)) for v in np.linspace(-reach, reach, 5)})
    drawn = []
    for k, step in enumerate(steps):
        j = int(np.clip(j0 + step, 0, len(sc) - 1))
        profile = ndimage.gaussian_filter1d(corr[:, j], 1.0, mode="wrap")
        # without a wake there is no crest to line up: the sections are drawn as they are
        shift = 0.0 if lambda_ob is None else _central_peak(rc, profile, 0.5 * lambda_ob)
        label = f"s = {sc[j]:.3g}" + (f", shifted {-shift:+.3g}" if shift else "")
        ax_cut.plot(rc - shift, profile, ls=_LINE_STYLES[k % 4], lw=1.1, label=label)
        drawn.append(profile)
    if lambda_ob is not None:
        label = rf"$\pm\lambda_{{ob}}$ = {lambda_ob:.3g} $r_h$"
        if pitch is not None:
            label += f", pitch {pitch:.0f}°"
        for sign in (-1, 1):
            ax_cut.axvline(sign * lambda_ob, color="C3", ls="--", lw=1.0,
                           label=label if sign > 0 else None)
    else:
        ax_cut.text(0.02, 0.96, r"no wake crest found ($\lambda_{ob}$ undefined)",
                    transform=ax_cut.transAxes, va="top")
    ax_cut.axhline(1.0, color="0.6", lw=0.6, zorder=0)
    xlabel = r"$r\ [r_h]$" if lambda_ob is None else r"$r$ $-$ its central crest $[r_h]$"
    ax_cut.set(xlabel=xlabel, ylabel=r"$\overline{\mathrm{Corr}}$ at constant s",
               xlim=(rc[0], rc[-1]))
    prof_lo, prof_hi = min(p.min() for p in drawn), max(p.max() for p in drawn)
    pad = 0.08 * (prof_hi - prof_lo) + 1e-6
    ax_cut.set_ylim(prof_lo - pad, prof_hi + 2.5 * pad)  # room for the note at the top
    ax_cut.legend(frameon=False, fontsize="x-small", loc="lower center")
    ax_cut.set_title("cross sections at constant s (Fig. 14)", fontsize="medium")
    _ticks_in((ax_map, ax_cut))
    return fig


# --- synthetic occultations (``ringbox observe``; analysis/occultation.py) --------------------
# phi is measured from the radial direction (+x) toward the orbital motion (+y); phi + 180 sees
# the ring mirrored in its mid-plane (the same in the mean). The polar figure draws 0-360
# degrees, 0 to the right and +y up, as the face-on snapshot is drawn.


def _tau_clipped(tau, r_max):
    """tau_obs as floats, each non-finite value (T = 0: opaque; None) set to ``r_max``, and the
    mask of those."""
    tau = np.array([np.nan if v is None else v for v in np.ravel(tau)], dtype=float)
    opaque = ~np.isfinite(tau)
    return np.where(opaque, r_max, tau), opaque


def draw_asymmetry(azimuths, tau_obs, elevations, *, tau_err=None, phi_wake=None,
                   phi_model=None, title=None) -> Figure:
    """The observed normal optical depth tau_obs(phi) of each elevation B < 90 degrees as a
    polar plot over 0-360 degrees: the azimuthal asymmetry of Colwell et al. (2006).

    ``azimuths`` in degrees, covering [0, 360), or [0, 180): then each curve is drawn again at
    phi + 180, which sees the mirrored ring (the same in the mean). ``tau_obs`` has shape
    (len(elevations), len(azimuths)), ``tau_err`` the same (a band of +-1 error); a non-finite
    or None tau_obs (no ray through, T = 0) is drawn at the rim with a cross. ``phi_wake``
    (degrees) is the wakes' axis from their pitch angle, 90 + pitch, drawn as a radial line
    (and + 180); ``phi_model`` the axis of the opaque-wake model's fit, dashed. The face-on
    row (B = 90) is left out: its tau_obs does not depend on phi.
    """
    phi = np.asarray(azimuths, dtype=float) % 360.0
    order = np.argsort(phi)
    phi = phi[order]
    rows = [(float(b), np.asarray(row, dtype=object)[order],
             None if tau_err is None else np.asarray(err, dtype=object)[order])
            for b, row, err in zip(elevations, tau_obs,
                                   tau_err if tau_err is not None else [None] * len(elevations),
                                   strict=True) if float(b) < 90.0]
    finite = [float(v) + (float(e) if e is not None and np.isfinite(float(e)) else 0.0)
              for _, row, err in rows
              for v, e in zip(row, err if err is not None else [None] * len(row), strict=True)
              if v is not None and np.isfinite(float(v))]
    r_max = 1.1 * max(finite) if finite and max(finite) > 0 else 1.0
    copies = 2 if phi.max(initial=0.0) < 180.0 else 1

    def around(a):  # the curve closed at 360, the half drawn twice where only half was given
        return np.concatenate([a] * copies + [a[:1]])

    theta = np.radians(np.concatenate([phi + 180.0 * c for c in range(copies)]
                                      + [phi[:1] + 360.0]))

    fig = _new_figure(figsize=(7.6, 5.6), layout="constrained")
    ax = fig.add_subplot(projection="polar")
    ax.set_theta_zero_location("E")
    ax.set_theta_direction(1)
    opaque_labelled = False
    for k, (b, row, err) in enumerate(rows):
        color = f"C{k % 10}"
        tau, opaque = _tau_clipped(row, r_max)
        ring = around(tau)
        ax.plot(theta, ring, color=color, lw=1.4, ls=_LINE_STYLES[k % 4],
                label=f"B = {b:g}°")
        if err is not None:
            e = np.array([np.nan if v is None else v for v in err], dtype=float)
            e = np.where(np.isfinite(e) & ~opaque, e, 0.0)
            e = around(e)
            ax.fill_between(theta, np.clip(ring - e, 0.0, r_max), np.clip(ring + e, 0.0, r_max),
                            color=color, alpha=0.2, lw=0)
        if opaque.any():
            hit = around(opaque)
            ax.plot(theta[hit], ring[hit], "x", color=color, ms=6,
                    label=None if opaque_labelled else "opaque (T = 0), at the rim")
            opaque_labelled = True
    for angle, style, label in ((phi_wake, "-", "wake axis (pitch)"),
                                (phi_model, "--", "wake axis (model fit)")):
        if angle is None or not np.isfinite(angle):
            continue
        a = math.radians(angle % 180.0)
        ax.plot([a, a, np.nan, a + math.pi, a + math.pi], [0.0, r_max, np.nan, 0.0, r_max],
                color="k", ls=style, lw=1.0, label=f"{label}, {angle % 180.0:.0f}°")
    ax.set_ylim(0.0, r_max)
    ax.set_thetagrids(range(0, 360, 30))
    ax.set_rlabel_position(100.0)
    ax.set_xlabel(r"$\phi$ [deg] from radial ($+x$) toward the orbital motion ($+y$); "
                  r"radius $\tau_{obs} = -\sin B\,\ln T$", fontsize="small")
    fig.legend(frameon=False, fontsize="small", loc="outside right upper")
    heading = r"observed optical depth $\tau_{obs}(\phi)$"
    ax.set_title(heading if title is None else f"{title}\n{heading}", fontsize="medium")
    return fig


def draw_occultation_profile(x, T, elevation, azimuth, *, T_err=None, T_face=None,
                             title=None) -> Figure:
    """A radial scan across the box as an occultation records it: the transmission T in bins
    centred at ``x`` (r_h) above, and below the optical depth an observer infers from it,
    tau_obs = -sin B ln T (B = ``elevation``, phi = ``azimuth``, degrees), with T's sampling
    error ``T_err`` as a band. ``T_face``, the face-on (B = 90) scan on the same bins, is
    overlaid in grey. A bin no ray gets through (T = 0, tau infinite) is marked at the top of
    the lower panel.
    """
    x = np.asarray(x, dtype=float)
    T = np.asarray(T, dtype=float)
    fig = _new_figure(figsize=(6.4, 5.0), layout="constrained")
    ax_t, ax_tau = fig.subplots(2, 1, sharex=True)
    view = f"B = {elevation:g}°, φ = {azimuth:g}°"
    ax_t.step(x, T, where="mid", color=_PARTICLE_COLOR, lw=1.2, label=view)
    if T_err is not None:
        e = np.asarray(T_err, dtype=float)
        ax_t.fill_between(x, np.clip(T - e, 0, 1), np.clip(T + e, 0, 1), step="mid",
                          color=_PARTICLE_COLOR, alpha=0.2, lw=0)
    curves = [(T, elevation, dict(color=_PARTICLE_COLOR, lw=1.2), view)]
    if T_face is not None:
        T_face = np.asarray(T_face, dtype=float)
        ax_t.step(x, T_face, where="mid", color="0.55", lw=1.0, ls="--",
                  label="face-on, B = 90°")
        curves.append((T_face, 90.0, dict(color="0.55", lw=1.0, ls="--"), "face-on, B = 90°"))
    taus = [(-math.sin(math.radians(b)) * np.log(np.where(c > 0, c, np.nan)), style, label)
            for c, b, style, label in curves]
    finite = np.concatenate([t[np.isfinite(t)] for t, _, _ in taus])
    top = 1.1 * float(finite.max()) if finite.size and finite.max() > 0 else 1.0
    for (tau, style, label), (c, _, _, _) in zip(taus, curves, strict=True):
        ax_tau.step(x, tau, where="mid", label=label, **style)
        if np.any(c <= 0):
            ax_tau.plot(x[c <= 0], np.full(int(np.sum(c <= 0)), top), "v",
                        color=style["color"], ms=4, label=f"opaque (T = 0), {label}")
    ax_t.set(ylabel="transmission $T$", ylim=(0, 1.02))
    ax_tau.set(ylabel=r"$\tau_{obs} = -\sin B\,\ln T$", ylim=(0, 1.05 * top),
               xlabel=r"radial position $x\ [r_h]$", xlim=(x.min(initial=0.0) - 0.5 * _step(x),
                                                           x.max(initial=0.0) + 0.5 * _step(x)))
    ax_t.legend(frameon=False, fontsize="small", loc="upper right")
    ax_tau.legend(frameon=False, fontsize="x-small", loc="upper left", ncols=2)
    heading = f"occultation profile, {view}"
    ax_t.set_title(heading if title is None else f"{title}\n{heading}", fontsize="medium")
    _ticks_in((ax_t, ax_tau))
    return fig


def _step(x) -> float:
    return float(x[1] - x[0]) if len(x) > 1 else 1.0


def plot_movie(frames, lx, ly, r_p, path, *, fps: float = 5.0, title=None) -> Path:
    """Face-on views of the ring over time as an animated GIF (PillowWriter) or, for a path
    ending in .mp4, a video (needs ffmpeg). ``frames`` is an iterable of ``(t, pos)``."""
    from matplotlib import animation

    path = Path(path)
    if path.suffix.lower() == ".mp4":
        if not animation.FFMpegWriter.isAvailable():
            raise RuntimeError("writing .mp4 needs ffmpeg, which is not installed; use .gif")
        writer = animation.FFMpegWriter(fps=fps)
    else:
        writer = animation.PillowWriter(fps=fps)
    width = min(5.0, 7.5 * lx / ly)
    fig = _new_figure(figsize=(width + 0.9, width * ly / lx + 0.9))
    ax = fig.add_axes((0.7 / (width + 0.9), 0.55 / (width * ly / lx + 0.9),
                       width / (width + 0.9), width * ly / lx / (width * ly / lx + 0.9)))
    with writer.saving(fig, str(path), dpi=100):
        for t, pos in frames:
            ax.cla()
            pos = np.asarray(pos, dtype=float)
            _circles(ax, *_images_face_on(pos, lx, ly, r_p, t), facecolors=_PARTICLE_COLOR)
            ax.set(xlim=(-lx / 2, lx / 2), ylim=(-ly / 2, ly / 2), xlabel=r"$x\ [r_h]$",
                   ylabel=r"$y\ [r_h]$")
            ax.set_aspect("equal")
            ax.tick_params(direction="in", top=True, right=True)
            heading = f"{_orbits_label(t)},  N = {len(pos):,}"
            ax.set_title(heading if title is None else f"{title}  {heading}",
                         fontsize="small")
            writer.grab_frame()
    return path


# --- reproduction reports (ringbox reproduce) --------------------------------------------------


def draw_comparison(points, *, xlabel, ylabel, title=None, xticks=None, lines=()) -> Figure:
    """A quantity against a parameter, with error bars, like Fig. 3 (paper, Salo, ringbox).

    ``points`` is a list of ``(label, x, y, yerr)`` with equal-length sequences (yerr may hold
    None); ``xticks`` optional ``(positions, labels)`` for a categorical axis; ``lines`` a list
    of ``(label, x, y)`` drawn as dashed curves (e.g. Q = 2).
    """
    fig = _new_figure(figsize=(6.0, 4.2), layout="constrained")
    ax = fig.subplots()
    xs = [v for _, x, _, _ in points for v in x]
    # the series side by side, so that error bars at one x do not hide each other
    spread = 0.08 if xticks is not None else 0.012 * ((max(xs) - min(xs)) if xs else 0.0)
    for k, (label, x, y, yerr) in enumerate(points):
        keep = [i for i, v in enumerate(y) if v is not None]
        if not keep:
            continue
        err = [0.0 if yerr is None or yerr[i] is None else yerr[i] for i in keep]
        offset = spread * (k - (len(points) - 1) / 2)
        ax.errorbar([x[i] + offset for i in keep], [y[i] for i in keep], yerr=err,
                    fmt=_MARKERS[k % len(_MARKERS)], ms=6, capsize=3, lw=1.0,
                    mfc="none" if k == 1 else None, label=label)
    for label, x, y in lines:
        ax.plot(x, y, "--", color="0.5", lw=1.0, label=label)
    if xticks is not None:
        ax.set_xticks(*xticks, rotation=45, ha="right", fontsize="small")
    ax.set(xlabel=xlabel, ylabel=ylabel)
    ax.legend(frameon=False, fontsize="small")
    if title:
        ax.set_title(title, fontsize="medium")
    _ticks_in(ax)
    return fig


def draw_series_overlay(series, *, ylabel=r"$\langle v_x^2\rangle^{1/2}\ [r_h\Omega]$",
                        title=None) -> Figure:
    """Several runs' timeseries on one axis, like Fig. 4. ``series`` is a list of
    ``(label, t, y, t_min)``: t and t_min (the start of the average, dotted; may be None) in
    1/Omega."""
    fig = _new_figure(figsize=(7.0, 4.4), layout="constrained")
    ax = fig.subplots()
    for k, (label, t, y, t_min) in enumerate(series):
        color = f"C{k % 10}"
        ax.plot(np.asarray(t) / T_ORBIT, y, color=color, lw=0.8,
                ls=_LINE_STYLES[(k // 10) % 4], label=label)
        if t_min is not None:
            ax.axvline(t_min / T_ORBIT, color=color, ls=":", lw=0.8)
    ax.set(xlabel=r"$t\ [T_K]$", ylabel=ylabel)
    ax.set_ylim(bottom=0)
    ax.legend(frameon=False, fontsize="small", ncols=2 if len(series) > 6 else 1)
    if title:
        ax.set_title(title, fontsize="medium")
    _ticks_in(ax)
    return fig


def _is_real(v) -> bool:
    return isinstance(v, int | float | np.integer | np.floating) and not isinstance(v, bool)


def draw_sweep(rows, quantity: str, param: str, *, others=(), err: str | None = None,
               xlabel: str | None = None, ylabel: str | None = None, title=None) -> Figure:
    """A quantity of a sweep's summary table against one swept parameter, one line per
    combination of the values of the ``others`` swept parameters (``ringbox sweep --plot``).

    ``rows``: dicts, one per run (``ringbox.tools.sweep.summary_table``), holding ``param``,
    the ``others`` and ``quantity`` (any units: the labels say them). Error bars from the
    column ``err`` (default ``<quantity>_err`` where rows hold it: the error of the mean). A
    run whose quantity is None or not finite is left out; a numeric ``param`` is an axis in
    its units, any other (integrator names, booleans) is categorical, in the order met.
    CannotPlot when no run has a finite value of ``quantity``, or it is not a number.
    """
    rows = list(rows)
    if err is None and any(r.get(f"{quantity}_err") is not None for r in rows):
        err = f"{quantity}_err"
    text = [r[quantity] for r in rows if r.get(quantity) is not None
            and not _is_real(r[quantity])]
    if text:
        raise CannotPlot(f"{quantity} is not a number (it is {text[0]!r} for a run)")
    points = [r for r in rows if _is_real(r.get(quantity)) and math.isfinite(r[quantity])
              and r.get(param) is not None]
    if not points:
        raise CannotPlot(f"no run has a value of {quantity}")
    numeric = all(_is_real(r[param]) for r in points)
    order = list(dict.fromkeys(r[param] for r in rows if r.get(param) is not None))
    position = (lambda v: float(v)) if numeric else order.index
    groups: dict[tuple, list] = {}
    for r in points:
        groups.setdefault(tuple(r.get(o) for o in others), []).append(r)
    fig = _new_figure(figsize=(6.0, 4.2), layout="constrained")
    ax = fig.subplots()
    for k, (key, members) in enumerate(groups.items()):
        members.sort(key=lambda r: position(r[param]))
        x = [position(r[param]) for r in members]
        y = [float(r[quantity]) for r in members]
        yerr = None
        if err is not None:
            yerr = [float(r[err]) if _is_real(r.get(err)) and math.isfinite(r[err]) else 0.0
                    for r in members]
        label = ", ".join(f"{o} = {v:g}" if _is_real(v) else f"{o} = {v}"
                          for o, v in zip(others, key, strict=True)) or None
        ax.errorbar(x, y, yerr=yerr, fmt=_MARKERS[k % len(_MARKERS)],
                    ls=_LINE_STYLES[(k // 10) % len(_LINE_STYLES)], color=f"C{k % 10}",
                    ms=5, capsize=3, lw=1.0, label=label)
    if not numeric:
        ax.set_xticks(range(len(order)), [str(v) for v in order])
    ax.set(xlabel=xlabel or param, ylabel=ylabel or quantity)
    if others:
        ax.legend(frameon=False, fontsize="small", ncols=2 if len(groups) > 6 else 1)
    if title:
        ax.set_title(title, fontsize="medium")
    _ticks_in(ax)
    return fig


# --- the same figures as PNG files: plot_*(..., path) draws, saves and returns the path --------


def plot_snapshot(pos, lx, ly, r_p, path, *, t=None, title=None) -> Path:
    """``draw_snapshot`` written to ``path``."""
    return save(draw_snapshot(pos, lx, ly, r_p, t=t, title=title), path)


def plot_timeseries(t, vx_rms, path, *, vy_rms=None, vz_rms=None, t_min=None,
                    vx_mean=None) -> Path:
    """``draw_timeseries`` written to ``path``."""
    return save(draw_timeseries(t, vx_rms, vy_rms=vy_rms, vz_rms=vz_rms, t_min=t_min,
                                vx_mean=vx_mean), path)


def plot_comparison(points, path, *, xlabel, ylabel, title=None, xticks=None, lines=()) -> Path:
    """``draw_comparison`` written to ``path``."""
    return save(draw_comparison(points, xlabel=xlabel, ylabel=ylabel, title=title,
                                xticks=xticks, lines=lines), path)


def plot_series_overlay(series, path, *, ylabel=r"$\langle v_x^2\rangle^{1/2}\ [r_h\Omega]$",
                        title=None) -> Path:
    """``draw_series_overlay`` written to ``path``."""
    return save(draw_series_overlay(series, ylabel=ylabel, title=title), path)


# --- the figures of a run (ringbox plot) ---------------------------------------------------------
# Each figure_* function reads what it needs from a run (``ringbox.open_run``), computes what it
# draws with ringbox.analysis and returns the Figure. Times given as options are in orbits, as
# on the command line; CannotPlot says that the run cannot give the figure, PlotOptionError
# that an option asks for what the run does not hold.


def run_title(run: Run) -> str:
    """The line that heads the analysis figures of a run: N, tau, epsilon, r_h / 2 r_p."""
    cfg = run.config
    return (f"N = {cfg['n']:,}, tau = {cfg['tau']:.3g}, epsilon = {cfg['epsilon']:.3g}, "
            f"r_h/2r_p = {cfg['rh_ratio']:.3g}")


def _snapshot_index(run: Run, index: int) -> int:
    """``index`` (negative counts from the end) as 0 <= i < run.n_snapshots."""
    k = run.n_snapshots
    if k == 0:
        raise CannotPlot(f"'{run.path}' has no snapshots")
    if not -k <= index < k:
        raise PlotOptionError(f"'{run.path}' has {k} snapshots; the snapshot index must be in "
                              f"[{-k}, {k - 1}], got {index}.", "index")
    return index % k


def _thinned(n: int, most: int) -> range:
    return range(0, n, max(1, math.ceil(n / most)))


def figure_snapshot(run: Run, index: int = -1, units: str = "hill") -> Figure:
    """Face-on and edge-on view of snapshot ``index`` of the run (Fig. 2), each particle at its
    true size; ``units`` "si" draws a ring given in SI in metres (its config's scale)."""
    snap = run.snapshot(_snapshot_index(run, index))
    cfg = run.config
    radius = particle_radius(cfg["rh_ratio"]) if snap.radius is None else snap.radius
    pos, lx, ly, unit = snap.pos, cfg["lx"], cfg["ly"], "r_h"
    if units == "si":
        r_h = _scale(run).r_h
        pos, lx, ly, radius, unit = pos * r_h, lx * r_h, ly * r_h, radius * r_h, r"\mathrm{m}"
    law = cfg.get("restitution", "constant")
    restitution = (f"epsilon = {cfg['epsilon']:.3g}" if law == "constant"
                   else f"restitution {law}")
    title = f"tau = {cfg['tau']:.3g}, {restitution}, r_h/2r_p = {cfg['rh_ratio']:.3g}"
    if snap.radius is not None:
        title += f", radii {radius.min():.3g}-{radius.max():.3g} {'m' if units == 'si' else 'r_h'}"
    return draw_snapshot(pos, lx, ly, radius, t=snap.t, title=title, unit=unit)


def _scale(run: Run):
    """The run's units.PhysicalScale (its config's scale), or PlotOptionError: SI needs a ring
    given in SI."""
    from .core.units import PhysicalScale

    if run.config.get("scale") is None:
        raise PlotOptionError(f"'{run.path}' was set up in Hill units and holds no physical "
                              "scale; --units si needs a ring given in SI", "units")
    return PhysicalScale.from_dict(run.config["scale"])


def figure_timeseries(run: Run, *, t_min: float | None = None, units: str = "hill") -> Figure:
    """Velocity dispersions in time (Fig. 4), the start of the equilibrium and vx_rms's mean
    after it marked; ``t_min`` in orbits (default: the relaxation time of vx_rms); ``units``
    "si": in mm/s (a ring given in SI)."""
    scale = _scale(run) if units == "si" else None
    from . import analysis
    from .paper import summary

    ts = run.timeseries
    if ts.n_rows == 0:
        raise CannotPlot(f"'{run.path}' has no timeseries rows yet")
    start = summary.equilibrium_start(run, t_min)
    mean = None
    if start is not None and np.any(ts.t >= start):
        mean = analysis.equilibrium(ts.t, ts.vx_rms, start).mean
    return draw_timeseries(ts.t, ts.vx_rms, vy_rms=ts.get("vy_rms"), vz_rms=ts.get("vz_rms"),
                           t_min=start, vx_mean=mean, scale=scale)


def figure_viscosity(run: Run, *, t_min: float | None = None) -> Figure:
    """The viscosity's three parts and their sum in time, and the energy balance
    (core/transport.py); ``t_min`` in orbits (default: the relaxation time of vx_rms)."""
    from .paper import summary

    ts = run.timeseries
    if ts.n_rows == 0 or "nu_total" not in ts:
        raise CannotPlot(f"'{run.path}' holds no viscosity columns (a run with "
                         "record_viscosity = false, or one older than them)")
    start = summary.equilibrium_start(run, t_min)
    means = {}
    if start is not None:
        for name in ("nu_trans", "nu_coll", "nu_grav", "nu_total"):
            eq = summary.finite_equilibrium(ts.t, ts[name], start)
            means[name] = None if eq is None else eq.mean
    fig = draw_viscosity(ts.t, {k: ts[k] for k in ("nu_trans", "nu_coll", "nu_grav",
                                                    "nu_total")},
                         heating=ts.heating, dissipation=ts.dissipation,
                         overlap_work=ts.overlap_work, t_min=start, means=means)
    fig.suptitle(run_title(run), fontsize="medium")
    return fig


def figure_spectrum(run: Run, *, t_min: float | None = None) -> Figure:
    """Power spectrum of vx_rms(t) after ``t_min`` (orbits; default: the relaxation time), the
    peak marked (Fig. 6)."""
    from .paper import summary

    start = summary.equilibrium_start(run, t_min)
    try:
        period, power, peak = summary.spectrum(run, start)
    except summary.AnalysisError as e:
        raise CannotPlot(str(e)) from None
    title = f"{run_title(run)}\nvx_rms after t = {(start or 0.0) / T_ORBIT:.3g} orbits"
    return draw_spectrum(
        period, power, peak=None if peak.period is None else peak.period / T_ORBIT,
        peak_err=None if peak.uncertainty is None else peak.uncertainty / T_ORBIT,
        candidate=peak.candidate / T_ORBIT, significance=peak.significance,
        power_fraction=peak.power_fraction, title=title)


def _finite_snapshot(run: Run, i: int):
    """Snapshot i, or CannotPlot if it holds non-finite values (the diagnostic snapshot of a
    state that ran away): its statistics would all be NaN."""
    snap = run.snapshot(i)
    if not (np.isfinite(snap.pos).all() and np.isfinite(snap.vel).all()):
        raise CannotPlot(f"snapshot {i % run.n_snapshots} of '{run.path}' holds non-finite "
                         "positions or velocities (a state that ran away)")
    return snap


def figure_velocity(run: Run, index: int = -1) -> Figure:
    """Peculiar velocities (vx, vy + 1.5 x) of snapshot ``index``, the major axis of their
    ellipse drawn (Fig. 8b)."""
    from . import analysis
    from .core.box import peculiar

    snap = _finite_snapshot(run, _snapshot_index(run, index))
    u = peculiar(snap.pos, snap.vel)
    e = analysis.velocity_ellipse(u[:, 0], u[:, 1])
    return draw_velocity(u[:, 0], u[:, 1], angle=e.angle, axis_ratio=e.axis_ratio, t=snap.t,
                         title=run_title(run))


def figure_ks(run: Run, index: int = -1) -> Figure:
    """Cumulative distribution of vx / vx_rms against the Gaussian's (Fig. 8c), for snapshot
    ``index`` and the two before it."""
    from . import analysis
    from .core.box import peculiar

    last = _snapshot_index(run, index)
    samples = []
    for i in range(max(0, last - 2), last + 1):
        snap = run.snapshot(i)
        vx = peculiar(snap.pos, snap.vel)[:, 0]
        if len(vx) < 2 or not np.any(vx) or not np.isfinite(vx).all():
            continue
        rms = np.sqrt(np.mean(vx * vx))
        samples.append((snap.t, vx / rms, analysis.ks_gaussian(vx)))
    if not samples:
        raise CannotPlot("no snapshot with moving particles")
    return draw_ks(samples, title=run_title(run))


def _tracks(snaps, ids, path):
    """Times, x and peculiar vx of particles ``ids`` in snapshots ``snaps``, as (T,), (T, k)."""
    from .core.box import peculiar

    times, xs, vxs = [], [], []
    for s in snaps:
        order = np.argsort(s.id)
        where = np.minimum(np.searchsorted(s.id, ids, sorter=order), len(order) - 1)
        rows = order[where]
        missing = [i for i, r in zip(ids, rows, strict=True) if s.id[r] != i]
        if missing:
            raise PlotOptionError(f"Particle id {missing[0]} is not in the snapshot at "
                                  f"t = {s.t / T_ORBIT:.4g} orbits of '{path}'.", "ids")
        times.append(s.t)
        xs.append(s.pos[rows, 0])
        vxs.append(peculiar(s.pos[rows], s.vel[rows])[:, 0])
    return np.array(times), np.array(xs), np.array(vxs)


def figure_tracks(run: Run, *, ids=None) -> Figure:
    """x(t) and vx(t) of particles ``ids`` (default: three spread over the ids) over the last
    ``MAX_TRACK_SNAPSHOTS`` snapshots, x continuous across the radial boundary (Figs. 8d, 8e)."""
    from . import analysis

    if run.n_snapshots < 2:
        raise CannotPlot(f"'{run.path}' has fewer than 2 snapshots")
    first = max(0, run.n_snapshots - MAX_TRACK_SNAPSHOTS)
    snaps = [run.snapshot(i) for i in range(first, run.n_snapshots)]
    if ids is None:
        pool = np.sort(snaps[0].id)
        ids = [int(pool[int(q * (len(pool) - 1))]) for q in (1 / 6, 1 / 2, 5 / 6)]
        ids = list(dict.fromkeys(ids))
    times, xs, vxs = _tracks(snaps, ids, run.path)
    lx = float(run.config["lx"])
    spacing = float(np.max(np.diff(times)))
    note = None
    if spacing <= TRACK_MAX_SPACING:
        x = analysis.unwrap_tracks(times, xs, vxs, lx)
    else:
        # unwrap_tracks tells a crossing from motion by the trapezoidal step 0.5 (vx + vx') dt,
        # which is worse than no prediction once dt is a sizeable part of an epicycle (a whole
        # orbit brings x back to where it was): with zero velocities it takes the shortest jump.
        x = analysis.unwrap_tracks(times, xs, np.zeros_like(vxs), lx)
        note = (f"snapshots {spacing / T_ORBIT:.3g} t_K apart: epicycles not resolved;\n"
                "each boundary crossing taken as the shortest jump")
    return draw_tracks(times, x, vxs, ids, lx, title=run_title(run), note=note)


def figure_bulk(run: Run) -> Figure:
    """Bulk and local vx dispersions over (at most ``MAX_BULK_SNAPSHOTS`` of) the snapshots,
    against the total and the timeseries (Fig. 11)."""
    from . import analysis

    if run.n_snapshots == 0:
        raise CannotPlot(f"'{run.path}' has no snapshots")
    cfg = run.config
    rows = []
    for i in _thinned(run.n_snapshots, MAX_BULK_SNAPSHOTS):
        s = run.snapshot(i)
        try:
            d = analysis.bulk_local_dispersions(s.pos, s.vel, cfg["lx"], cfg["ly"], s.t)
        except ValueError:
            continue
        rows.append((s.t, d["vx_rms"], d["vx_bulk_rms"], d["vx_local_rms"]))
    if not rows:
        raise CannotPlot("the 10 nearest neighbours reach beyond half the box")
    t, total, bulk, local = (np.array(c) for c in zip(*rows, strict=True))
    ts = run.timeseries
    return draw_bulk(t, total, bulk, local, series_t=ts.get("t"), series_vx=ts.get("vx_rms"),
                     title=run_title(run))


def figure_regions(run: Run, index: int = -1) -> Figure:
    """Three small regions of snapshot ``index`` marked in space and in the total, local and
    bulk velocity spaces (Figs. 10, 12)."""
    from . import analysis
    from .core.box import peculiar

    snap = _finite_snapshot(run, _snapshot_index(run, index))
    cfg = run.config
    u = peculiar(snap.pos, snap.vel)
    try:
        bulk = analysis.bulk_velocity(snap.pos, snap.vel, cfg["lx"], cfg["ly"], snap.t)
    except ValueError as e:
        raise CannotPlot(str(e)) from None
    return draw_regions(snap.pos, u, bulk, u - bulk, cfg["lx"], cfg["ly"], t=snap.t,
                        title=run_title(run))


def figure_correlation(run: Run, index: int = -1) -> Figure:
    """Autocorrelation map of the positions of snapshot ``index`` and its cross sections,
    lambda_ob marked (Figs. 13, 14)."""
    from . import analysis

    snap = _finite_snapshot(run, _snapshot_index(run, index))
    cfg = run.config
    if len(snap.pos) < 2:
        raise CannotPlot("fewer than 2 particles")
    r_edges, s_edges, corr = analysis.autocorrelation_map(snap.pos, cfg["lx"], cfg["ly"], snap.t)
    lam, pitch = analysis.wake_wavelength(r_edges, s_edges, corr)
    return draw_correlation(r_edges, s_edges, corr, lambda_ob=lam, pitch=pitch, t=snap.t,
                            title=run_title(run))


def figure_observation(run: Run, obs: dict) -> Figure:
    """The polar figure of ``ringbox observe``: tau_obs(phi) of each elevation below 90
    degrees from ``obs`` (``paper.observe.observe_run``'s dict for this run), the wakes' axis
    from the pitch angle and the wake model's fit marked."""
    fan = obs["fan"]
    model = obs.get("wake_model") or {}
    times = obs.get("snapshot_times") or []
    when = f"{obs['n_rays']:,} rays per direction"
    if times:
        span = f"{times[0]:.3g}" + (f"-{times[-1]:.3g}" if len(times) > 1 else "")
        when = f"{len(times)} snapshot{'s' * (len(times) != 1)} (t = {span} orbits), {when}"
    return draw_asymmetry(obs["azimuths"], fan["tau_obs"], obs["elevations"],
                          tau_err=fan.get("tau_obs_err"), phi_wake=obs.get("phi_wake_from_pitch"),
                          phi_model=model.get("phi_wake"), title=f"{run_title(run)}\n{when}")


#: The default geometry of ``figure_occultation_profile``: the radial line of sight, across
#: trailing wakes, at B = 30 degrees (a UVIS elevation, Colwell et al. 2006: lower ones leave
#: most 1 r_h bins of a tau 1.2 ring opaque across the wakes), in bins of 1 r_h.
PROFILE_ELEVATION = 30.0
PROFILE_AZIMUTH = 0.0
PROFILE_RESOLUTION = 1.0


def figure_occultation_profile(run: Run, *, index: int = -1,
                               elevation: float = PROFILE_ELEVATION,
                               azimuth: float = PROFILE_AZIMUTH,
                               resolution: float = PROFILE_RESOLUTION) -> Figure:
    """A radial occultation scan (analysis/occultation.py ``occultation_profile``) of snapshot
    ``index`` at elevation B and azimuth phi (degrees) in bins of ``resolution`` (r_h), with
    the face-on scan on the same bins; ValueError for a B outside (0, 90] or a resolution that
    is not positive."""
    from .analysis import occultation as oc
    from .core.box import ShearingBox
    from .paper.observe import snapshot_radius

    snap = _finite_snapshot(run, _snapshot_index(run, index))
    cfg = run.config
    box = ShearingBox(float(cfg["lx"]), float(cfg["ly"]))
    radius = snapshot_radius(run, snap)
    x, T, T_err = oc.occultation_profile(snap.pos, radius, box, snap.t, elevation, azimuth,
                                         resolution=resolution)
    _, T_face, _ = oc.occultation_profile(snap.pos, radius, box, snap.t, 90.0, 0.0,
                                          resolution=resolution)
    return draw_occultation_profile(
        x, T, elevation, azimuth, T_err=T_err, T_face=T_face,
        title=f"{run_title(run)}\n{_orbits_label(snap.t)}, bins of {resolution:g} r_h")


def write_movie(run: Run, path, *, max_frames: int = MAX_MOVIE_FRAMES) -> Path:
    """Face-on views over (at most ``max_frames`` of) the run's snapshots as an animated GIF,
    or a video for a path ending in .mp4 (RuntimeError without ffmpeg); returns the path."""
    if run.n_snapshots == 0:
        raise CannotPlot(f"'{run.path}' has no snapshots")
    cfg = run.config
    frames = ((s.t, s.pos) for s in (run.snapshot(i)
                                     for i in _thinned(run.n_snapshots, max_frames)))
    # a size distribution's radii, in the snapshots' order (which a run never changes)
    radius = run.snapshot(0).radius
    return plot_movie(frames, cfg["lx"], cfg["ly"],
                      particle_radius(cfg["rh_ratio"]) if radius is None else radius, path,
                      title=f"tau = {cfg['tau']:.3g}")


SI_AXIS_OFFSET = -0.22  # axes fractions below the Hill x axis: its tick labels and label fit
# an axis label's Hill unit -> (its SI unit in TeX, the unit's name in summary.SI_UNITS, which
# holds the conversions); r_h Omega before r_h, which it contains
_SI_AXES = ((r"[r_h\Omega]", r"[\mathrm{mm\,s^{-1}}]", "r_h Omega"),
            (r"[r_h^2\Omega]", r"[\mathrm{m^2\,s^{-1}}]", "r_h^2 Omega"),
            (r"[r_h^2\Omega^3]", r"[\mathrm{W\,kg^{-1}}]", "r_h^2 Omega^3"),
            (r"[r_h]", r"[\mathrm{m}]", "r_h"),
            (r"[T_K]", r"[\mathrm{h}]", "t_K"))


def with_si_axes(fig: Figure, scale) -> Figure:
    """Give every axis of ``fig`` labelled in a Hill unit (r_h, r_h Omega, T_K) a secondary
    axis in SI (m, mm/s, hours: x below the Hill one, y on the right), for a run whose ring was
    given in SI (``scale``: its units.PhysicalScale); returns fig."""
    from .paper.summary import SI_UNITS

    for ax in fig.axes:
        for which, label in (("x", ax.get_xlabel()), ("y", ax.get_ylabel())):
            for hill, si, unit in _SI_AXES:
                if hill in label:
                    f = SI_UNITS[unit][1](scale)
                    funcs = (lambda v, f=f: v * f, lambda v, f=f: v / f)
                    if which == "x":  # below the Hill axis: the title keeps the top
                        sec = ax.secondary_xaxis(SI_AXIS_OFFSET, functions=funcs)
                        sec.set_xlabel(label.replace(hill, si))
                    else:
                        sec = ax.secondary_yaxis("right", functions=funcs)
                        sec.set_ylabel(label.replace(hill, si))
                    break
    return fig


def _kind(figure: Callable[..., Figure], *options: str) -> Callable[..., Figure]:
    """``figure`` as an entry of FIGURES, called as (run, *, index, ids, t_min) and passing on
    the options that ``figure`` takes."""
    def entry(run: Run, *, index: int = -1, ids=None, t_min: float | None = None,
              units: str = "hill") -> Figure:
        given = {"index": index, "ids": ids, "t_min": t_min, "units": units}
        fig = figure(run, **{name: given[name] for name in options})
        if units == "si" and "units" not in options:  # drawn in Hill units: SI beside them
            with_si_axes(fig, _scale(run))
        return fig

    entry.__name__, entry.__doc__ = figure.__name__, figure.__doc__
    return entry


# kind -> function(run, *, index=-1, ids=None, t_min=None, units="hill") -> Figure, in the
# order of
# ``ringbox plot --kind all``; the movie, a file of many frames, is write_movie
FIGURES: dict[str, Callable[..., Figure]] = {
    "snapshot": _kind(figure_snapshot, "index", "units"),
    "timeseries": _kind(figure_timeseries, "t_min", "units"),
    "spectrum": _kind(figure_spectrum, "t_min"),
    "viscosity": _kind(figure_viscosity, "t_min"),
    "velocity": _kind(figure_velocity, "index"),
    "ks": _kind(figure_ks, "index"),
    "tracks": _kind(figure_tracks, "ids"),
    "bulk": _kind(figure_bulk),
    "regions": _kind(figure_regions, "index"),
    "correlation": _kind(figure_correlation, "index"),
}
