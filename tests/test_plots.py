import numpy as np
from matplotlib.image import imread

from ringbox.plots import _images_face_on, plot_snapshot, plot_timeseries

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _assert_png_with_content(path):
    assert path.read_bytes()[:8] == PNG_SIGNATURE
    image = imread(path)
    assert image.ndim == 3 and min(image.shape[:2]) > 100
    assert image[..., :3].var() > 0


def test_plot_snapshot_writes_a_png(tmp_path):
    rng = np.random.default_rng(0)
    lx, ly, r_p, n = 60.0, 60.0, 0.74, 2000
    pos = np.column_stack([rng.uniform(-lx / 2, lx / 2, n), rng.uniform(-ly / 2, ly / 2, n),
                           rng.normal(0, 1.0, n)])
    out = plot_snapshot(pos, lx, ly, r_p, tmp_path / "snap.png", t=2 * np.pi * 3, title="test")
    assert out == tmp_path / "snap.png"
    _assert_png_with_content(out)


def test_plot_timeseries_writes_a_png(tmp_path):
    t = np.linspace(0, 20 * np.pi, 300)
    out = plot_timeseries(t, 2 + np.exp(-t / 10), tmp_path / "ts.png",
                          vy_rms=1 + np.exp(-t / 10), vz_rms=np.full_like(t, 0.8))
    _assert_png_with_content(out)


def test_edge_images_follow_the_shearing_box():
    lx, ly, r_p, t = 10.0, 20.0, 0.5, 0.3
    pos = np.array([[4.8, 9.8, 0.0], [0.0, 0.0, 0.0]])
    xy, _ = _images_face_on(pos, lx, ly, r_p, t)
    shifted_y = (9.8 + 1.5 * lx * t + ly / 2) % ly - ly / 2
    expected = {(4.8, 9.8), (4.8, 9.8 - ly), (0.0, 0.0), (4.8 - lx, shifted_y)}
    assert {(round(x, 9), round(y, 9)) for x, y in xy} == {
        (round(x, 9), round(y, 9)) for x, y in expected
    }
    # without t the sheared radial images are unknown, so only the periodic y images are drawn
    assert len(_images_face_on(pos, lx, ly, r_p, None)[0]) == 3


def test_edge_images_use_the_box_offset_reduced_mod_ly():
    # 1.5 lx t is several box lengths here: the images are those of the unreduced shear rule
    from ringbox.core.box import ShearingBox

    lx, ly, r_p, t = 10.0, 20.0, 0.5, 7.3
    rng = np.random.default_rng(1)
    pos = np.column_stack([rng.uniform(-lx / 2, lx / 2, 200), rng.uniform(-ly / 2, ly / 2, 200),
                           np.zeros(200)])
    xy, _ = _images_face_on(pos, lx, ly, r_p, t)
    x, y = pos[:, 0], pos[:, 1]
    expected = [(a, b) for a, b in zip(x, y, strict=True)]
    for side in (1, -1):
        near = side * x > lx / 2 - r_p
        expected += [(a - side * lx, b + side * 1.5 * lx * t) for a, b in zip(x[near], y[near],
                                                                             strict=True)]
    wrapped = {(round(a, 6), round((b + ly / 2) % ly - ly / 2, 6)) for a, b in expected}
    drawn = {(round(a, 6), round(b, 6)) for a, b in xy if -ly / 2 <= b < ly / 2}
    assert drawn == wrapped
    assert 1.5 * lx * t > 2 * ly > ShearingBox(lx, ly).offset(t)


def test_draw_functions_return_figures_and_plot_functions_save_them(tmp_path):
    from matplotlib.figure import Figure

    from ringbox.plots import draw_snapshot, draw_timeseries, save

    pos = np.array([[0.0, 0.0, 0.0], [4.9, 9.9, 0.5]])
    fig = draw_snapshot(pos, 10.0, 20.0, 0.5, t=1.0)
    assert isinstance(fig, Figure)
    t = np.linspace(0, 20 * np.pi, 50)
    assert isinstance(draw_timeseries(t, 2 + np.sin(t)), Figure)
    _assert_png_with_content(save(fig, tmp_path / "s.png"))


def test_regions_are_periodic_in_y_only():
    from ringbox.plots import region_members

    lx, ly = 40.0, 40.0
    # a centre at (0.25 lx, 0.45 ly) = (10, 18): ly further in y is the same place, but the
    # regions are not continued across the radial edges (x = -29 is 1 from 10 - lx)
    pos = np.array([[10.0, 18.0 + 3.0 - ly, 0.0], [10.0, 18.0 - 6.0, 0.0], [-29.0, 18.0, 0.0]])
    (mask,) = region_members(pos, lx, ly, centres=((0.25, 0.45),), radius=5.0)
    assert mask.tolist() == [True, False, False]


def test_edge_images_with_radii_carry_each_particles_own_radius(tmp_path):
    lx, ly, t = 10.0, 20.0, 0.0
    # both 0.3 from the top edge: only the big one (radius 0.5) is cut by it
    pos = np.array([[0.0, 9.7, 0.0], [3.0, 9.7, 0.0]])
    radii = np.array([0.5, 0.2])
    xy, r = _images_face_on(pos, lx, ly, radii, t)
    assert len(xy) == 3 and list(r) == [0.5, 0.2, 0.5]
    assert tuple(np.round(xy[2], 9)) == (0.0, round(9.7 - ly, 9))
    fig = plot_snapshot(pos, lx, ly, radii, tmp_path / "sized.png", t=t)
    _assert_png_with_content(fig)
