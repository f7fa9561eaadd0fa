"""Data out and back in: Response NPZ round trip, xarray export, version and provenance."""

import dataclasses
import json
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest

import vcb_jax as vcb
from vcb_jax import io, provenance
from vcb_jax.crossing import export


@pytest.fixture(scope="module")
def response():
    # a short crossing with two probes: every field has its own shape
    sec = vcb.Section(EA1=1.38e10, EI1=2.3e7, EA2=6.18e9, EI2=2.16e9, r=0.6, ks=5e8, m=1235.5)
    br = vcb.Bridge(spans=(12.0,), section=sec, elements_per_span=6)
    return vcb.simulate(br, vcb.Vehicle(mass=1000.0, stiffness=4e5, speed=20.0), 2e-3,
                        probes=(3.0, 6.0))


def test_response_round_trip_is_bit_for_bit(response, tmp_path):
    path = response.save(tmp_path / "run")  # no suffix: a folder holding response.npz
    assert path == tmp_path / "run" / export.FILE_NAME
    for source in (path, path.parent):  # the file or its folder
        back = vcb.Response.load(source)
        for f in dataclasses.fields(response):
            a, b = np.asarray(getattr(response, f.name)), np.asarray(getattr(back, f.name))
            assert a.dtype == b.dtype and a.shape == b.shape, f.name
            assert a.tobytes() == b.tobytes(), f.name
    with np.load(path) as z:
        header = json.loads(str(z["header"]))
    assert header["units"]["bridge_acc"] == "m/s^2"
    assert header["shapes"]["bridge_acc"] == list(np.shape(response.bridge_acc))
    assert header["provenance"]["version"] == vcb.__version__
    assert not list(path.parent.glob(".*.tmp"))  # written through a temporary file


def test_response_load_refuses_other_files(tmp_path):
    np.savez(tmp_path / "other.npz", a=np.zeros(3))
    with pytest.raises(ValueError, match="not a Response file"):
        vcb.Response.load(tmp_path / "other.npz")
    with pytest.raises(FileNotFoundError, match="response.npz"):
        vcb.Response.load(tmp_path)


def test_response_to_xarray(response, tmp_path):
    xr = pytest.importorskip("xarray")
    ds = response.to_xarray()
    assert isinstance(ds, xr.Dataset)
    np.testing.assert_array_equal(ds["time"].values, np.asarray(response.t))
    np.testing.assert_array_equal(ds["probe"].values, [3.0, 6.0])
    assert ds["bridge_acc"].dims == ("time", "probe")
    assert ds["bridge_acc"].attrs["units"] == "m/s^2" and ds["time"].attrs["units"] == "s"
    np.testing.assert_array_equal(ds["bridge_acc"].sel(probe=6.0).values, np.asarray(response.bridge_acc)[:, 1])
    ds.to_netcdf(tmp_path / "r.nc")  # NetCDF through xarray (scipy's netCDF3 writer at least)
    with xr.open_dataset(tmp_path / "r.nc") as back:
        np.testing.assert_array_equal(back["vehicle_acc"].values, np.asarray(response.vehicle_acc))


def test_to_xarray_without_xarray_names_the_extra(response, monkeypatch):
    monkeypatch.setitem(sys.modules, "xarray", None)  # import xarray raises ImportError
    with pytest.raises(ImportError, match=r"vcb_jax\[xarray\]"):
        response.to_xarray()


def test_version_and_provenance(tmp_path):
    assert vcb.__version__ == provenance.package_version() and vcb.__version__[0].isdigit()
    io.write_json(tmp_path / "a.json", {"x_m": 1.0}, stamp=True)
    block = json.loads((tmp_path / "a.json").read_text())["provenance"]
    assert block["version"] == vcb.__version__
    assert block["created_utc"].endswith("Z")
    assert block["units"]["ks"] == "N/m^2"
    assert {"python", "jax", "numpy", "git_commit"} <= set(block)
    given = provenance.provenance(inputs={"preset": "jiubao"}, seeds={"roughness": 3})
    assert given["inputs"] == {"preset": "jiubao"} and given["seeds"] == {"roughness": 3}


def test_provenance_without_git(monkeypatch):
    # no git on PATH: no failure, the commit is None
    provenance.git_commit.cache_clear()
    monkeypatch.setenv("PATH", "/nonexistent")
    try:
        assert provenance.provenance()["git_commit"] is None
    finally:
        provenance.git_commit.cache_clear()


def test_cli_version():
    env = {**os.environ, "PYTHONPATH": str(pathlib.Path(__file__).resolve().parents[1])}
    run = subprocess.run([sys.executable, "-m", "vcb_jax", "--version"], capture_output=True, text=True,
                         timeout=120, env=env)
    assert run.returncode == 0 and run.stdout.strip() == f"vcb {vcb.__version__}"


def _mc_result(grade):
    from vcb_jax.montecarlo.results import MCResult

    f = np.array([[1.0, 2.1], [np.nan, 1.9]])
    fe = np.array([1.0, 2.0])
    err = f / fe - 1
    return MCResult(frequencies=f, fe_frequencies=fe, matched=f, error=err, success=np.abs(err) <= 0.06,
                    finite=np.array([True, True]), tolerance=0.06, parameters={"grade": grade},
                    timings={"total_s": 1.0})


def test_montecarlo_load_takes_the_folder_and_returns_one_object_per_run(tmp_path):
    from vcb_jax import montecarlo as mc

    one = _mc_result("A")
    one.save(tmp_path / "a")
    back = mc.load(tmp_path / "a")  # the folder (IsADirectoryError before)
    np.testing.assert_array_equal(back.frequencies, one.frequencies)
    assert back.parameters == {"grade": "A"}
    assert "provenance" in json.loads((tmp_path / "a" / "montecarlo.json").read_text())
    mc.save_runs(tmp_path / "b" / "montecarlo.npz", [one])  # what `vcb montecarlo` writes for one run
    assert isinstance(mc.load(tmp_path / "b"), type(one))
    mc.save_runs(tmp_path / "c" / "montecarlo.npz", [one, _mc_result("C")], "grade", ["A", "C"])
    assert [r.parameters["grade"] for r in mc.load(tmp_path / "c")] == ["A", "C"]
    with pytest.raises(FileNotFoundError, match="no Monte-Carlo"):
        mc.load(tmp_path)
