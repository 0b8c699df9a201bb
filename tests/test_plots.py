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
    xy = _images_face_on(pos, lx, ly, r_p, t)
    shifted_y = (9.8 + 1.5 * lx * t + ly / 2) % ly - ly / 2
    expected = {(4.8, 9.8), (4.8, 9.8 - ly), (0.0, 0.0), (4.8 - lx, shifted_y)}
    assert {(round(x, 9), round(y, 9)) for x, y in xy} == {
        (round(x, 9), round(y, 9)) for x, y in expected
    }
    # without t the sheared radial images are unknown, so only the periodic y images are drawn
    assert len(_images_face_on(pos, lx, ly, r_p, None)) == 3
