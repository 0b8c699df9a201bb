"""Rays through the shearing-periodic sheet: which rays of a parallel bundle a particle blocks
(the compiled half of analysis/occultation.py, which holds the geometry's derivation).

A ray with direction d = (cos B cos phi, cos B sin phi, sin B) is labelled by its foot, the point
where it crosses z = 0. A sphere (c, r) blocks it when the foot lies inside the sphere's shadow
on z = 0 cast along d: an ellipse centred on (c_x - c_z cot B cos phi, c_y - c_z cot B sin phi),
semi-axis r across the azimuth phi and r / sin B along it. The images of a particle at radial
offset k lx sit at (x + k lx, y - k offset + m ly) at the snapshot's time, so their shadows are
the shadow's images on the same lattice: a ray, however slanted and however many boxes it
crosses, meets every image of every particle exactly when its foot, taken into the box, meets
one of the shadows drawn into the box with their lattice images.

``shadow_cells`` draws the shadows into a grid of cells over the box (each shadow, with each
lattice image whose bounding box reaches into the box, listed in every cell its bounding box
overlaps, as a CSR table); ``blocked`` tests each foot against the shadows of its cell.
"""

import math

import numba as nb
import numpy as np


@nb.njit(cache=True)
def shadow_centres(pos, lx, ly, offset, shift_x, shift_y):
    """Centres of the shadows on z = 0 (each particle moved by z (shift_x, shift_y), with
    shift = -cot B (cos phi, sin phi)), taken into the box by the lattice of its images."""
    n = pos.shape[0]
    cx = np.empty(n)
    cy = np.empty(n)
    for i in range(n):
        x = pos[i, 0] + pos[i, 2] * shift_x
        y = pos[i, 1] + pos[i, 2] * shift_y
        k = math.floor((x + 0.5 * lx) / lx)
        x -= k * lx
        y += k * offset  # the point at x + k lx, y - k offset is the image of (x, y)
        y -= ly * math.floor((y + 0.5 * ly) / ly)
        cx[i] = x
        cy[i] = y
    return cx, cy


@nb.njit(cache=True)
def _image_ranges(c, w, length):
    """Lattice indices k whose image c + k length of [c - w, c + w] reaches into
    [-length/2, length/2)."""
    return (math.ceil((-0.5 * length - w - c) / length),
            math.floor((0.5 * length + w - c) / length))


@nb.njit(cache=True)
def _cell_range(lo, hi, length, n):
    """Cells (of n across [-length/2, length/2)) that [lo, hi] overlaps, clipped to the box."""
    h = length / n
    a = max(int(math.floor((lo + 0.5 * length) / h)), 0)
    b = min(int(math.floor((hi + 0.5 * length) / h)), n - 1)
    return a, b


@nb.njit(cache=True)
def _visit(cx, cy, wx, wy, lx, ly, offset, nx, ny, counts, start, ex, ey, er, radius):
    """One pass over every shadow image that reaches into the box: with ``start`` None, count
    the entries of each cell into ``counts``; else write them (``counts`` then is each cell's
    fill so far)."""
    for i in range(cx.shape[0]):
        k0, k1 = _image_ranges(cx[i], wx[i], lx)
        for k in range(k0, k1 + 1):
            xk = cx[i] + k * lx
            yk0 = cy[i] - k * offset
            m0, m1 = _image_ranges(yk0, wy[i], ly)
            for m in range(m0, m1 + 1):
                yk = yk0 + m * ly
                a, b = _cell_range(xk - wx[i], xk + wx[i], lx, nx)
                c, d = _cell_range(yk - wy[i], yk + wy[i], ly, ny)
                for ix in range(a, b + 1):
                    for iy in range(c, d + 1):
                        cell = ix * ny + iy
                        if start is None:
                            counts[cell] += 1
                        else:
                            j = start[cell] + counts[cell]
                            ex[j] = xk
                            ey[j] = yk
                            er[j] = radius[i]
                            counts[cell] += 1


@nb.njit(cache=True)
def shadow_cells(cx, cy, radius, wx, wy, lx, ly, offset, nx, ny):
    """CSR table of the shadows' images per cell: (start (nx ny + 1,), x, y, r of each entry).
    ``wx``, ``wy`` are each shadow's bounding half-widths."""
    counts = np.zeros(nx * ny, dtype=np.int64)
    dummy = np.empty(0)
    _visit(cx, cy, wx, wy, lx, ly, offset, nx, ny, counts, None, dummy, dummy, dummy, radius)
    start = np.zeros(nx * ny + 1, dtype=np.int64)
    for c in range(nx * ny):
        start[c + 1] = start[c] + counts[c]
    total = start[nx * ny]
    ex = np.empty(total)
    ey = np.empty(total)
    er = np.empty(total)
    counts[:] = 0
    _visit(cx, cy, wx, wy, lx, ly, offset, nx, ny, counts, start, ex, ey, er, radius)
    return start, ex, ey, er


@nb.njit(cache=True, parallel=True)
def blocked(fx, fy, start, ex, ey, er, lx, ly, nx, ny, cos_phi, sin_phi, sin_b):
    """For each foot (fx, fy) in the box, whether a shadow covers it: the foot's offset from
    the shadow's centre, u along the azimuth and v across it, is inside when
    (u sin B)^2 + v^2 < r^2."""
    out = np.zeros(fx.shape[0], dtype=np.bool_)
    hx = lx / nx
    hy = ly / ny
    for n in nb.prange(fx.shape[0]):
        ix = min(max(int(math.floor((fx[n] + 0.5 * lx) / hx)), 0), nx - 1)
        iy = min(max(int(math.floor((fy[n] + 0.5 * ly) / hy)), 0), ny - 1)
        cell = ix * ny + iy
        for j in range(start[cell], start[cell + 1]):
            dx = fx[n] - ex[j]
            dy = fy[n] - ey[j]
            u = (dx * cos_phi + dy * sin_phi) * sin_b
            v = -dx * sin_phi + dy * cos_phi
            if u * u + v * v < er[j] * er[j]:
                out[n] = True
                break
    return out
