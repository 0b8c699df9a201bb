"""Self-describing run files (issue 16, items 1-2): every dataset says its units and meaning,
the timeseries is a netCDF-style table with t as its dimension scale (xarray reads it as the
coordinate), kept so through resume, truncation and older files; Timeseries.to_dataframe and
to_xarray; the names ``ringbox`` exports."""

from __future__ import annotations

import math
import shutil
import subprocess
import sys

import h5py
import numpy as np
import pytest

from ringbox import RingConfig, Simulation, open_run
from ringbox.core import carry
from ringbox.core.runfile import (
    SCALE_ATTRS,
    TIMESERIES_COLUMNS,
    UNITS_SYSTEM,
    RunWriter,
    Timeseries,
)

xr = pytest.importorskip("xarray")
pd = pytest.importorskip("pandas")
pytest.importorskip("h5netcdf")

# a sized ring (radii 4x apart), so that /particles and the checkpoint's radius and mass exist,
# with the transport columns (record_viscosity, the default)
SIZED = dict(tau=0.3, lx=20.0, ly=20.0, rh_ratio=0.82, size_distribution="power",
             size_ratio=4.0, size_index=3.0, seed=5, integrator="sei", sample_every=0.01,
             snapshot_every=0.05, checkpoint_every=0.05)
END = 0.1  # orbits


@pytest.fixture(scope="module")
def fresh(tmp_path_factory):
    path = tmp_path_factory.mktemp("self_describing") / "run.h5"
    Simulation(RingConfig(**SIZED, orbits=END)).run(output=path)
    return path


def _copy(path, tmp_path, name="copy.h5"):
    out = tmp_path / name
    shutil.copyfile(path, out)
    return out


def _datasets(path) -> dict[str, dict]:
    out = {}
    with h5py.File(path, "r") as f:
        def visit(name, obj):
            if isinstance(obj, h5py.Dataset):
                out[name] = {k: obj.attrs[k] for k in ("units", "description") if k in obj.attrs}
        f.visititems(visit)
    return out


def _text(value) -> str:
    return value.decode() if isinstance(value, bytes) else str(value)


def _xarray(path):
    with xr.open_dataset(path, group="timeseries", engine="h5netcdf") as ds:
        return ds.load()


def _assert_same_table(ds, series) -> None:
    """The xarray Dataset ds holds exactly the timeseries: t as its one dimension and
    coordinate, every other column a variable along it with its values and units."""
    assert dict(ds.sizes) == {"t": series.n_rows}
    assert list(ds.coords) == ["t"]
    np.testing.assert_array_equal(ds["t"].values, series.t)
    assert set(ds.data_vars) == set(series) - {"t"}
    for name in series:
        np.testing.assert_array_equal(ds[name].values, series[name])  # NaNs equal
        assert ds[name].dtype == series[name].dtype
        assert ds[name].attrs["units"] == TIMESERIES_COLUMNS[name][0]
        assert ds[name].attrs["description"] == TIMESERIES_COLUMNS[name][1]


# --- 1. units and descriptions everywhere ---------------------------------------------------


def test_every_dataset_of_a_fresh_run_file_has_units_and_a_description(fresh):
    found = _datasets(fresh)
    groups = {name.split("/")[0] for name in found}
    assert groups == {"timeseries", "snapshots", "particles", "checkpoint"}
    for name, attrs in found.items():
        assert set(attrs) == {"units", "description"}, name
        units, text = _text(attrs["units"]), _text(attrs["description"])
        assert units != "unknown", f"{name} is not in the tables of core/runfile.py"
        assert text and "\n" not in text, name
    expected = {"timeseries/t": "1/Omega", "timeseries/vx_rms": "r_h Omega",
                "timeseries/n_collisions": "", "timeseries/nu_total": "r_h^2 Omega",
                "timeseries/heating": "r_h^2 Omega^3", "timeseries/dt": "1/Omega",
                "snapshots/000000/pos": "r_h", "snapshots/000000/vel": "r_h Omega",
                "snapshots/000000/id": "", "particles/radius": "r_h",
                "particles/mass": "r_h^3 Omega^2 / G", "checkpoint/pos": "r_h",
                "checkpoint/g": "r_h Omega^2", "checkpoint/jg": "r_h Omega^3",
                "checkpoint/radius": "r_h"}
    assert {k: _text(found[k]["units"]) for k in expected} == expected
    # every column a sample has is described (the transport ones included)
    assert set(open_run(fresh).timeseries) == set(TIMESERIES_COLUMNS)


def test_the_root_says_the_unit_system_and_t_says_the_orbit(fresh):
    run = open_run(fresh)
    assert run.attrs["units_system"] == UNITS_SYSTEM
    for word in ("r_h", "1/Omega", "2 pi", "G = 1"):
        assert word in UNITS_SYSTEM
    assert "ringbox run" in run.attrs["description"]
    with h5py.File(fresh, "r") as f:
        assert f["timeseries/t"].attrs["orbit"] == pytest.approx(2 * math.pi, rel=1e-15)
        assert all(_text(g.attrs["t_units"]) == "1/Omega" for g in f["snapshots"].values())
    # a snapshot's time in orbits, as the attribute says
    assert run.snapshot_times[-1] / (2 * math.pi) == pytest.approx(END)


# --- 2. xarray, pandas ----------------------------------------------------------------------


def test_xarray_reads_the_timeseries_with_t_as_its_coordinate(fresh):
    run = open_run(fresh)
    assert run.timeseries.n_rows == round(END / SIZED["sample_every"]) + 1
    ds = _xarray(fresh)
    _assert_same_table(ds, run.timeseries)
    assert ds["t"].attrs["orbit"] == pytest.approx(2 * math.pi)
    assert ds.attrs["units_system"] == UNITS_SYSTEM


def test_to_xarray_and_to_dataframe_hold_the_arrays(fresh):
    series = open_run(fresh).timeseries
    ds = series.to_xarray()
    _assert_same_table(ds, series)
    assert ds.identical(_xarray(fresh))  # the same Dataset as the file read by xarray
    ds["vx_rms"][0] = -1.0
    assert series.vx_rms[0] > 0  # a copy

    df = series.to_dataframe()
    assert df.index.name == "t"
    np.testing.assert_array_equal(df.index.to_numpy(), series.t)
    assert list(df.columns) == [name for name in series if name != "t"]
    for name in df.columns:
        np.testing.assert_array_equal(df[name].to_numpy(), series[name])
        assert df[name].dtype == series[name].dtype
    assert df.attrs["units"] == {name: TIMESERIES_COLUMNS[name][0] for name in series}
    assert df.attrs["units"]["t"] == "1/Omega" and df.attrs["units"]["vx_rms"] == "r_h Omega"
    assert df.attrs["description"]["n_collisions"] == TIMESERIES_COLUMNS["n_collisions"][1]
    # the time in orbits, as the docstring says
    assert (df.index / df.attrs["orbit"])[-1] == pytest.approx(END)


def test_a_timeseries_without_t_or_without_pandas_fails_in_one_sentence(monkeypatch):
    series = Timeseries({"a": np.arange(3.0)})
    assert series.units == {"a": "unknown"}
    with pytest.raises(ValueError, match="no t column"):
        series.to_dataframe()
    monkeypatch.setitem(sys.modules, "pandas", None)  # import pandas raises ImportError
    monkeypatch.setitem(sys.modules, "xarray", None)
    with pytest.raises(ImportError, match="pip install pandas"):
        Timeseries({"t": np.arange(3.0)}).to_dataframe()
    with pytest.raises(ImportError, match="pip install xarray"):
        Timeseries({"t": np.arange(3.0)}).to_xarray()


# --- 3. the scales through resume, truncation, new columns ------------------------------------


def _row(t: float, **extra) -> dict:
    return {"t": t, "vx_rms": 1.0 + t, "n_collisions": int(10 * t), "mean_epsilon": math.nan,
            **extra}


def test_appends_truncation_and_new_columns_keep_the_dimension_scale(tmp_path):
    path = tmp_path / "w.h5"
    with RunWriter.create(path, {"orbits": 1.0}) as w:
        for k in range(5):
            w.append_sample(_row(0.5 * k))
        w.commit()
    _assert_same_table(_xarray(path), open_run(path).timeseries)

    with RunWriter.reopen(path) as w:  # truncated, then appended to, in one commit
        w.drop_after(1.0)
        for t in (1.25, 1.5, 1.75):
            w.append_sample(_row(t))
        w.commit()
    series = open_run(path).timeseries
    np.testing.assert_array_equal(series.t, [0.0, 0.5, 1.0, 1.25, 1.5, 1.75])
    _assert_same_table(_xarray(path), series)

    with RunWriter.reopen(path) as w:  # truncated alone
        w.drop_after(0.5)
        w.commit()
    _assert_same_table(_xarray(path), open_run(path).timeseries)
    assert open_run(path).timeseries.n_rows == 2

    with RunWriter.reopen(path) as w:  # a float column new to the file: NaN before
        w.append_sample(_row(0.75, dt=0.01))
        w.commit()
    series = open_run(path).timeseries
    np.testing.assert_array_equal(series.dt, [math.nan, math.nan, 0.01])
    _assert_same_table(_xarray(path), series)


def test_a_resumed_run_stays_readable_by_xarray(fresh, tmp_path):
    path = _copy(fresh, tmp_path)
    Simulation.resume(path).run(orbits=END + 0.05)
    run = open_run(path)
    assert run.timeseries.t[-1] / (2 * math.pi) == pytest.approx(END + 0.05)
    _assert_same_table(_xarray(path), run.timeseries)


# --- 4. files older than the attributes, copies that carry broken scales ----------------------


def _strip(path) -> None:
    """Make path a file as ringbox wrote it before these attributes: no units, descriptions,
    dimension scales, root description or unit system."""
    with h5py.File(path, "r+") as f:
        def visit(_name, obj):
            for key in {"units", "description", "t_units", "orbit", *SCALE_ATTRS} & set(obj.attrs):
                del obj.attrs[key]
        f.visititems(visit)
        for key in ("description", "units_system"):
            del f.attrs[key]


def test_an_old_file_opens_and_its_resume_makes_it_self_describing(fresh, tmp_path):
    path = _copy(fresh, tmp_path)
    _strip(path)
    assert all(not attrs for attrs in _datasets(path).values())
    with h5py.File(path, "r") as f:
        assert not f["timeseries/t"].is_scale
    run = open_run(path)  # no error
    ref = open_run(fresh)
    for name in ref.timeseries:
        np.testing.assert_array_equal(run.timeseries[name], ref.timeseries[name])
    # units from the table when the file has none
    assert run.timeseries.units == {name: TIMESERIES_COLUMNS[name][0] for name in ref.timeseries}
    _assert_same_table(run.timeseries.to_xarray(), ref.timeseries)
    assert run.timeseries.to_dataframe().attrs["units"]["vx_rms"] == "r_h Omega"
    np.testing.assert_array_equal(run.snapshot(-1).pos, ref.snapshot(-1).pos)

    Simulation.resume(path).run(orbits=END + 0.02)
    resumed = open_run(path)
    _assert_same_table(_xarray(path), resumed.timeseries)
    columns = {k: v for k, v in _datasets(path).items() if k.startswith("timeseries/")}
    assert all(set(v) == {"units", "description"} for v in columns.values())


def _append_one_row(path) -> None:
    series = open_run(path).timeseries
    with RunWriter.reopen(path) as w:
        row = {name: series[name][-1].item() for name in series}
        row["t"] += 1.0
        w.append_sample(row)
        w.commit()


def test_a_copy_with_broken_scales_is_repaired_by_its_next_commit(fresh, tmp_path):
    """A tool that copies the columns with all their attributes (core/carry.py does) copies the
    scale's references into the source file; RunWriter makes the scale again."""
    out = tmp_path / "copied.h5"
    with h5py.File(fresh, "r") as src, h5py.File(out, "w") as dst:
        for key in src.attrs:
            dst.attrs[key] = src.attrs[key]
        for name in ("snapshots", "checkpoint", "particles"):
            src.copy(src[name], dst, name=name)
        ts = dst.create_group("timeseries", track_order=True)
        for name, ds in src["timeseries"].items():
            col = ts.create_dataset(name, data=ds[...], maxshape=(None,), chunks=ds.chunks)
            for key in ds.attrs:
                col.attrs.create(key, ds.attrs[key], dtype=ds.attrs.get_id(key).dtype)
    with h5py.File(out, "r") as f:
        assert not f["timeseries/t"].is_scale and "REFERENCE_LIST" in f["timeseries/t"].attrs
    n = open_run(out).timeseries.n_rows
    _append_one_row(out)
    run = open_run(out)
    assert run.timeseries.n_rows == n + 1
    _assert_same_table(_xarray(out), run.timeseries)


def test_a_carried_file_is_readable_by_xarray_as_packed(fresh, tmp_path):
    out = tmp_path / "carried.h5"
    carry.pack(fresh, out, after_orbits=0.0)
    _assert_same_table(_xarray(out), open_run(out).timeseries)


def test_a_carried_file_appended_to_is_readable_by_xarray(fresh, tmp_path):
    out = tmp_path / "carried.h5"
    carry.pack(fresh, out, after_orbits=0.0)
    _append_one_row(out)
    _assert_same_table(_xarray(out), open_run(out).timeseries)


# --- 5. the names ringbox exports -------------------------------------------------------------


def test_ringbox_exports_the_notebook_names_lazily():
    code = """
import inspect, sys
import ringbox
heavy = [m for m in ("numba", "h5py", "pandas", "xarray", "dask") if m in sys.modules]
assert not heavy, heavy
import ringbox.core.units
assert ringbox.units is ringbox.core.units and ringbox.units.T_ORBIT > 6.28
assert "numba" not in sys.modules
from ringbox.core.runfile import Run
from ringbox.paper.observe import observe_run
from ringbox.paper.summary import summarize
import ringbox.tools.sweep
assert ringbox.Run is Run and ringbox.summarize is summarize
assert ringbox.observe_run is observe_run
assert ringbox.sweep is ringbox.tools.sweep and callable(ringbox.sweep.sweep)
assert "progress" in inspect.signature(ringbox.Simulation.run).parameters
missing = [name for name in ringbox.__all__ if not hasattr(ringbox, name)]
assert not missing, missing
assert set(ringbox.__all__) <= set(dir(ringbox))
print("ok")
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"
