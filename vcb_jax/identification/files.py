"""The files of an identification run and their loader.

``write_records`` stages, in a run's output folder (``io.OutputFolder``), the records that were
identified and their amplitude spectra, each as CSV (for a spreadsheet or a field tool; a
records.csv is a valid ``vcb identify --measured`` input) and NPZ (exact, with a JSON header):

    records.csv / records.npz   time_s and one column per record (m/s^2)
    spectra.csv / spectra.npz   f_hz and one amplitude column per record (the record's unit)

``load`` reads a run back (the folder or its identify.json) as one ``IdentifyRun``.
"""

from __future__ import annotations

import dataclasses
import io as _stdio
import json
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from vcb_jax import io, provenance

__all__ = ["write_records", "load", "IdentifyRun", "RECORD_FILES", "MAIN"]

MAIN = "identify.json"
RECORD_FILES = ("records.csv", "records.npz", "spectra.csv", "spectra.npz")
_UNIT_SUFFIX = {"m/s^2": "m_per_s2", "Hz": "hz", "s": "s"}


@dataclasses.dataclass(frozen=True)
class IdentifyRun:
    """One ``vcb identify`` run read back.

    result: identify.json as a dict; t: (n_t,) s; records: signal -> (n_t,) m/s^2 (the records
    identified, e.g. "vehicle_acc", "contact_acc", "bridge_acc"); f: (n_bins,) Hz; spectra:
    signal -> (n_bins,) amplitude, the record's unit; units: array name -> unit.
    """

    result: dict
    t: np.ndarray
    records: Mapping[str, np.ndarray]
    f: np.ndarray
    spectra: Mapping[str, np.ndarray]
    units: Mapping[str, str]

    @property
    def frequencies(self) -> dict[str, list]:
        """signal -> identified frequencies, Hz (None where not found), from identify.json."""
        return {s: v["frequencies_hz"] for s, v in self.result.get("identified", {}).items()}


def _csv(columns: Mapping[str, np.ndarray], comment: str) -> str:
    buf = _stdio.StringIO()
    names = list(columns)
    data = np.column_stack([np.asarray(columns[n], float) for n in names])
    buf.write("".join(f"# {line}\n" for line in comment.splitlines()))
    np.savetxt(buf, data, delimiter=",", header=",".join(names), comments="", fmt="%.17g")
    return buf.getvalue()


def _npz(path: Path, arrays: Mapping[str, np.ndarray], header: dict) -> None:
    def write(tmp):
        with open(tmp, "wb") as f:
            np.savez(f, header=np.array(json.dumps(header, default=io.jsonable)), **arrays)
    io.atomic_write(path, write)


def write_records(out: io.OutputFolder, t, records: Mapping[str, np.ndarray], idents: Mapping,
                  *, source: str = "") -> list[str]:
    """Stage ``RECORD_FILES`` in ``out``: the records (signal -> (n_t,) m/s^2, sampled at
    ``t``, s) and the spectra of ``idents`` (signal -> Identification, one per record, on one
    frequency grid). Returns the names staged. ValueError if a record's length is not t's, or
    the spectra's grids differ."""
    t = np.asarray(t, float)
    recs = {s: np.asarray(r, float) for s, r in records.items()}
    for s, r in recs.items():
        if r.shape != t.shape:
            raise ValueError(f"record {s}: shape {r.shape}; allowed: {t.shape} (the time axis)")
    grids = {s: np.asarray(i.spectrum.f) for s, i in idents.items()}
    f = next(iter(grids.values()))
    for s, g in grids.items():
        if g.shape != f.shape or not np.array_equal(g, f):
            raise ValueError(f"spectrum {s}: its frequency grid differs from the others'")
    spec = {s: np.asarray(i.spectrum.amplitude, float) for s, i in idents.items()}
    units = {"time_s": "s", "f_hz": "Hz", **{s: "m/s^2" for s in recs}}
    note = f"vcb identify {source}".rstrip() + f"; vcb_jax {provenance.package_version()}"
    out.write_text("records.csv", _csv({"time_s": t} | {f"{s}_m_per_s2": r for s, r in recs.items()},
                                      f"{note}\nrecords identified: time in s, accelerations in m/s^2"))
    out.write_text("spectra.csv", _csv({"f_hz": f} | {f"{s}_amplitude_m_per_s2": a for s, a in spec.items()},
                                      f"{note}\none-sided amplitude spectra (a sinusoid of amplitude "
                                      "a shows a peak of height a), m/s^2"))
    header = {"units": units, provenance.KEY: provenance.provenance()}
    _npz(out.stage("records.npz"), {"time_s": t, **recs}, header | {"kind": "records"})
    _npz(out.stage("spectra.npz"), {"f_hz": f, **spec}, header | {"kind": "spectra"})
    return list(RECORD_FILES)


def load(path) -> IdentifyRun:
    """Read an identify run: its --out folder, or the identify.json in it. Records and
    spectra come from the NPZ files (exact); a run without those files has empty ones.
    FileNotFoundError when there is no identify.json."""
    path = Path(path)
    folder = path if path.is_dir() else path.parent
    main = folder / MAIN if path.is_dir() else path
    if not main.is_file():
        raise FileNotFoundError(f"{path}: no {MAIN} (give a vcb identify --out folder or its {MAIN})")
    result = json.loads(main.read_text(encoding="utf-8"))
    arrays: dict[str, dict] = {}
    units: dict[str, str] = {}
    for kind in ("records", "spectra"):
        arrays[kind] = {}
        if (folder / f"{kind}.npz").is_file():
            with np.load(folder / f"{kind}.npz", allow_pickle=False) as z:
                arrays[kind] = {k: z[k] for k in z.files if k != "header"}
                units.update(json.loads(str(z["header"])).get("units", {}))
    rec, spec = arrays["records"], arrays["spectra"]
    return IdentifyRun(result=result, t=rec.pop("time_s", np.zeros(0)), records=rec,
                       f=spec.pop("f_hz", np.zeros(0)), spectra=spec, units=units)
