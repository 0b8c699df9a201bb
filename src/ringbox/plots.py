"""Figures of ring simulations, as PNG files.

Figures are built on ``matplotlib.figure.Figure`` directly, never through pyplot, so they need no
display, leave the global backend alone and are safe to make from worker threads.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.collections import EllipseCollection
from matplotlib.figure import Figure

from .units import SHEAR, T_ORBIT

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


def plot_timeseries(t, vx_rms, path, *, vy_rms=None, vz_rms=None, t_min=None,
                    vx_mean=None) -> Path:
    """Velocity dispersions against time in orbits, like Fig. 4 (t in 1/Omega).

    ``t_min`` (1/Omega), when given, marks the start of the equilibrium average, and
    ``vx_mean`` the equilibrium vx_rms drawn from there on.
    """
    path = Path(path)
    orbits = np.asarray(t, dtype=float) / T_ORBIT
    fig = Figure(figsize=(6.0, 3.6), layout="constrained")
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
    ax.set_xlim(orbits.min(initial=0.0), orbits.max(initial=1.0))
    ax.set_ylim(bottom=0)
    ax.tick_params(direction="in", top=True, right=True)
    ax.legend(frameon=False)
    fig.savefig(path, dpi=DPI)
    return path


# --- the paper's analysis figures (Figs. 6, 8, 11, 13, 14) -----------------------------------
# Each function takes arrays (computed by ringbox.analysis, see ringbox.summary and the
# ``ringbox plot`` command), draws one figure and writes it to ``path``, which it returns.

_LINE_STYLES = ("-", "--", "-.", ":")
_MARKERS = ("o", "^", "x", "s", "d")


def _finish(fig, ax_or_axes, path) -> Path:
    path = Path(path)
    for ax in np.atleast_1d(ax_or_axes):
        ax.tick_params(direction="in", top=True, right=True)
    fig.savefig(path, dpi=DPI)
    return path


def _orbits_label(t) -> str:
    return f"t = {t / T_ORBIT:.2f} orbits"


def plot_spectrum(period, power, path, *, peak=None, peak_err=None, candidate=None,
                  significance=None, power_fraction=None, title=None) -> Path:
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
    fig = Figure(figsize=(6.0, 3.8), layout="constrained")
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
    return _finish(fig, ax, path)


def plot_velocity(u_x, u_y, path, *, angle=None, axis_ratio=None, t=None, title=None) -> Path:
    """Scatter of the peculiar velocities (vx, vy + 1.5 x) of one snapshot, like Fig. 8b, with
    the major axis of the distribution (``angle`` in degrees from +vx towards +vy, as
    ``analysis.velocity_ellipse`` gives it) drawn through the mean."""
    u_x = np.asarray(u_x, dtype=float)
    u_y = np.asarray(u_y, dtype=float)
    fig = Figure(figsize=(5.2, 5.0), layout="constrained")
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
    heading = f"N = {len(u_x):,}" if t is None else f"{_orbits_label(t)},  N = {len(u_x):,}"
    ax.set_title(heading if title is None else f"{title}\n{heading}", fontsize="medium")
    return _finish(fig, ax, path)


# the paper's three marked regions (Fig. 10: radius 5 r_h at (-34, 11), (10, 30), (23, 3) r_h
# in its 85.2 r_h box), as fractions of the box so they scale to any box
REGION_CENTRES = ((-34 / 85.2, 11 / 85.2), (10 / 85.2, 30 / 85.2), (23 / 85.2, 3 / 85.2))
REGION_RADIUS = 5.0  # r_h
_REGION_STYLE = (("^", "C0"), ("o", "C3"), ("s", "C2"))


def region_members(pos, lx, ly, centres=REGION_CENTRES, radius=REGION_RADIUS):
    """Boolean masks of the particles within ``radius`` (in x, y, periodic in y) of each centre
    (given as fractions of lx, ly), as marked in the paper's Fig. 10."""
    pos = np.asarray(pos, dtype=float)
    masks = []
    for fx, fy in centres:
        dx = pos[:, 0] - fx * lx
        dy = pos[:, 1] - fy * ly
        dy -= ly * np.rint(dy / ly)
        masks.append(dx * dx + dy * dy <= radius * radius)
    return masks


def plot_regions(pos, u, u_bulk, u_local, lx, ly, path, *, t=None, title=None) -> Path:
    """Figs. 10 and 12: particles of three small regions of space marked in real space and in the
    (vx, vy + 1.5 x) velocity space, total, local and bulk. Neighbours that move coherently (the
    structured case) gather in the total and bulk velocity spaces and not in the local one."""
    pos = np.asarray(pos, dtype=float)
    masks = region_members(pos, lx, ly)
    fig = Figure(figsize=(13.0, 3.6), layout="constrained")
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
    return _finish(fig, axes, path)


def plot_ks(samples, path, *, title=None) -> Path:
    """Cumulative distributions of vx / <vx^2>^(1/2) against the Gaussian's, like Fig. 8c.

    ``samples`` is a list of ``(t, scaled_vx, probability)``: t in 1/Omega, the peculiar vx
    of a snapshot divided by its own rms, and its ``analysis.ks_gaussian`` probability.
    """
    from scipy.special import ndtr

    fig = Figure(figsize=(6.0, 4.2), layout="constrained")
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
    return _finish(fig, ax, path)


def plot_tracks(t, x, vx, ids, lx, path, *, title=None, note=None) -> Path:
    """x(t) and vx(t) of a few particles, like Figs. 8d and 8e.

    ``t`` (T,) in 1/Omega, ``x`` and ``vx`` (T, k) with x already made continuous across the
    radial boundary (``analysis.unwrap_tracks``); the box's edges +-lx/2 are dotted. The vx
    tracks are shifted apart, each with its own dotted zero line (as in Fig. 8e).
    """
    orbits = np.asarray(t, dtype=float) / T_ORBIT
    x = np.asarray(x, dtype=float).reshape(len(orbits), -1)
    vx = np.asarray(vx, dtype=float).reshape(len(orbits), -1)
    fig = Figure(figsize=(6.4, 6.4), layout="constrained")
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
    return _finish(fig, (ax_x, ax_v), path)


def plot_bulk(t, total, bulk, local, path, *, series_t=None, series_vx=None,
              title=None) -> Path:
    """Bulk and local vx dispersions over the snapshots against the total, like Fig. 11.

    ``t`` (1/Omega) are the snapshots' times and ``total``, ``bulk``, ``local`` their
    ``vx_rms``, ``vx_bulk_rms``, ``vx_local_rms`` (``analysis.bulk_local_dispersions``);
    ``series_t``, ``series_vx`` the timeseries' vx_rms, drawn thin behind them.
    """
    orbits = np.asarray(t, dtype=float) / T_ORBIT
    fig = Figure(figsize=(6.0, 4.4), layout="constrained")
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
    return _finish(fig, ax, path)


def _central_peak(r, profile, half_width):
    near = np.abs(r) <= half_width
    return float(r[near][np.argmax(profile[near])]) if np.any(near) else 0.0


def plot_correlation(r_edges, s_edges, corr, path, *, lambda_ob=None, pitch=None, t=None,
                     title=None) -> Path:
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
    fig = Figure(figsize=(width + 5.6, 5.4), layout="constrained")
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
    return _finish(fig, (ax_map, ax_cut), path)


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
    fig = Figure(figsize=(width + 0.9, width * ly / lx + 0.9))
    ax = fig.add_axes((0.7 / (width + 0.9), 0.55 / (width * ly / lx + 0.9),
                       width / (width + 0.9), width * ly / lx / (width * ly / lx + 0.9)))
    with writer.saving(fig, str(path), dpi=100):
        for t, pos in frames:
            ax.cla()
            pos = np.asarray(pos, dtype=float)
            _circles(ax, _images_face_on(pos, lx, ly, r_p, t), r_p, facecolors=_PARTICLE_COLOR)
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


def plot_comparison(points, path, *, xlabel, ylabel, title=None, xticks=None, lines=()) -> Path:
    """A quantity against a parameter, with error bars, like Fig. 3 (paper, Salo, ringbox).

    ``points`` is a list of ``(label, x, y, yerr)`` with equal-length sequences (yerr may hold
    None); ``xticks`` optional ``(positions, labels)`` for a categorical axis; ``lines`` a list
    of ``(label, x, y)`` drawn as dashed curves (e.g. Q = 2).
    """
    fig = Figure(figsize=(6.0, 4.2), layout="constrained")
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
    return _finish(fig, ax, path)


def plot_series_overlay(series, path, *, ylabel=r"$\langle v_x^2\rangle^{1/2}\ [r_h\Omega]$",
                        title=None) -> Path:
    """Several runs' timeseries on one axis, like Fig. 4. ``series`` is a list of
    ``(label, t, y, t_min)``: t and t_min (the start of the average, dotted; may be None) in
    1/Omega."""
    fig = Figure(figsize=(7.0, 4.4), layout="constrained")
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
    return _finish(fig, ax, path)
