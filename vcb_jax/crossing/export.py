"""A ``Response`` out to files and back: NPZ with a JSON header, and an xarray Dataset.

The NPZ holds one array per ``Response`` field under its own name and ``header``: JSON text
with ``format`` ("vcb_jax.Response"), ``format_version``, ``fields``, ``shapes``, ``dtypes``,
``units`` and ``provenance``. ``load_response`` reads it back bit for bit. Fields are written as
they are, whatever their shapes, so a Response with more vehicle degrees of freedom or axles
round-trips the same way.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from vcb_jax import io, provenance

__all__ = ["save_response", "load_response", "response_to_xarray", "UNITS", "FORMAT", "FILE_NAME"]

FORMAT = "vcb_jax.Response"
FORMAT_VERSION = 1
FILE_NAME = "response.npz"
"""The file ``load_response`` looks for when given a folder."""

UNITS = {"t": "s", "x": "m", "vehicle_disp": "m", "vehicle_vel": "m/s", "vehicle_acc": "m/s^2",
         "contact_force": "N", "bridge_disp": "m", "bridge_vel": "m/s", "bridge_acc": "m/s^2",
         "probes": "m", "finite": "1"}
"""SI unit of each Response field (a field not listed has unit None in the header)."""


def _fields(res) -> dict[str, np.ndarray]:
    return {f.name: np.asarray(getattr(res, f.name)) for f in dataclasses.fields(res)}


def save_response(res, path) -> Path:
    """Write ``res`` to ``path`` (.npz, uncompressed; atomic: ``io.atomic_write``). A folder
    path (an existing folder, or a name without suffix) gets ``FILE_NAME`` inside it. Returns
    the file written."""
    path = Path(path)
    if path.is_dir() or not path.suffix:
        path = path / FILE_NAME
    arrays = _fields(res)
    header = {"format": FORMAT, "format_version": FORMAT_VERSION, "fields": list(arrays),
              "shapes": {k: list(a.shape) for k, a in arrays.items()},
              "dtypes": {k: a.dtype.str for k, a in arrays.items()},
              "units": {k: UNITS.get(k) for k in arrays}, provenance.KEY: provenance.provenance()}

    def write(tmp):
        with open(tmp, "wb") as f:
            np.savez(f, header=np.array(json.dumps(header, default=io.jsonable)), **arrays)

    return io.atomic_write(path, write)


def load_response(path, cls=None):
    """Read a file written by ``save_response`` (or the ``FILE_NAME`` in a folder) into a
    ``Response`` of JAX arrays, equal bit for bit to what was saved.

    Raises FileNotFoundError (no such file, or a folder without ``FILE_NAME``) and ValueError
    (not a Response file, or fields that do not match this version's ``Response``)."""
    import jax.numpy as jnp

    if cls is None:
        from vcb_jax.crossing.simulate import Response as cls
    path = Path(path)
    if path.is_dir():
        if not (path / FILE_NAME).is_file():
            raise FileNotFoundError(f"{path}: a folder without {FILE_NAME}")
        path = path / FILE_NAME
    with np.load(path, allow_pickle=False) as z:
        if "header" not in z.files:
            raise ValueError(f"{path}: not a Response file (no header)")
        header = json.loads(str(z["header"]))
        if header.get("format") != FORMAT:
            raise ValueError(f"{path}: format = {header.get('format')!r}; allowed: {FORMAT!r}")
        want = [f.name for f in dataclasses.fields(cls)]
        if sorted(header["fields"]) != sorted(want):
            raise ValueError(f"{path}: fields {header['fields']} do not match Response's {want}")
        return cls(**{name: jnp.asarray(z[name]) for name in want})


def response_to_xarray(res):
    """An ``xarray.Dataset`` of ``res``: coordinates ``time`` (s) and ``probe`` (m, the probe
    positions); one variable per history field, dims ("time",) or ("time", "probe") (other
    trailing axes get "<field>_dim<k>"); units as the ``units`` attribute; 0-d fields (finite)
    and the package version as Dataset attributes. Needs the optional extra ``[xarray]``."""
    try:
        import xarray as xr
    except ImportError:
        raise ImportError("Response.to_xarray needs xarray, the optional extra: "
                          "pip install 'vcb_jax[xarray]'") from None
    arrays = _fields(res)
    t, probes = arrays.pop("t"), arrays.pop("probes")
    coords = {"time": ("time", t, {"units": UNITS["t"], "long_name": "time"}),
              "probe": ("probe", probes, {"units": UNITS["probes"], "long_name": "probe position"})}
    data, attrs = {}, {"source": f"vcb_jax {provenance.package_version()}"}
    for name, a in arrays.items():
        if a.ndim == 0:
            attrs[name] = int(a) if a.dtype == bool else a.item()
            continue
        dims = ["time"] + [("probe" if (name.startswith("bridge_") and k == 1 and a.shape[1] == probes.size)
                            else f"{name}_dim{k}") for k in range(1, a.ndim)]
        data[name] = (dims, a, {"units": UNITS.get(name) or ""})
    return xr.Dataset(data, coords=coords, attrs=attrs)
