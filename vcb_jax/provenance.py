"""Where a result came from: package version, git commit, time, library versions, inputs, seeds.

``provenance()`` is the block every JSON the package writes carries under ``"provenance"``
(``io.write_json(..., stamp=True)`` and ``io.OutputFolder`` add it when the payload has none).
It imports nothing of the package and never fails: a value it cannot find (no git, an uninstalled tree) is None.

Keys of JSON files name their unit as a suffix (``_hz``, ``_m``, ``_s``, ``_n``, ``_kg``,
``_n_per_m``, ...); the section's fields keep the dataclass names, whose units are ``UNITS``.
"""

from __future__ import annotations

import datetime
import functools
import importlib.metadata
import platform
import subprocess
import sys
import tomllib
from pathlib import Path

__all__ = ["provenance", "package_version", "git_commit", "UNITS", "KEY", "set_context"]

KEY = "provenance"
"""The key under which a JSON payload carries ``provenance()``."""

UNITS = {
    "EA1": "N", "EI1": "N m^2", "EA2": "N", "EI2": "N m^2", "r": "m", "ks": "N/m^2", "m": "kg/m",
    "prestress": "N", "damping_ratio": "1", "spans": "m", "mass": "kg", "stiffness": "N/m",
    "damping": "N s/m", "speed": "m/s", "acceleration": "m/s^2", "dt": "s", "t_end": "s",
    "probes": "m", "snr_db": "dB", "interference_dbw": "dBW", "f_min": "Hz", "f_max": "Hz",
}
"""Units (SI) of the keys that carry no unit suffix: the fields of ``Section``, ``Bridge``,
``Vehicle`` and the simulation and identification settings, as TOML and JSON spell them."""

_PACKAGE = "vcb_jax"
_ROOT = Path(__file__).resolve().parents[1]
_context: dict = {}


@functools.cache
def package_version() -> str:
    """The installed distribution's version; for a source tree that is not installed, the
    version in its pyproject.toml; else "0+unknown"."""
    try:
        return importlib.metadata.version(_PACKAGE)
    except importlib.metadata.PackageNotFoundError:
        pass
    try:
        with open(_ROOT / "pyproject.toml", "rb") as f:
            return str(tomllib.load(f)["project"]["version"])
    except (OSError, KeyError, tomllib.TOMLDecodeError):
        return "0+unknown"


@functools.cache
def git_commit() -> tuple[str | None, bool | None]:
    """(commit hash, dirty) of the git checkout the package is imported from, or (None, None)
    when it is not in one (an installed wheel) or git is missing. dirty: tracked files differ
    from the commit."""
    def git(*a):
        return subprocess.run(["git", "-C", str(_ROOT), *a], capture_output=True, text=True,
                              timeout=5, check=True).stdout.strip()
    try:
        top, commit = git("rev-parse", "--show-toplevel", "HEAD").splitlines()
        if Path(top).resolve() != _ROOT:
            return None, None
        return commit, bool(git("status", "--porcelain", "--untracked-files=no"))
    except (OSError, ValueError, subprocess.SubprocessError):
        return None, None


def _version_of(dist: str) -> str | None:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return None


def set_context(command_line=None, inputs=None, seeds=None) -> None:
    """Record this process's ``vcb`` command: its command line, its inputs (preset name, or
    config path and TOML text) and seeds; ``provenance`` uses them where its caller gives none.
    The CLI calls it; library use leaves it unset."""
    _context.clear()
    _context.update({k: v for k, v in (("command_line", command_line), ("inputs", inputs),
                                       ("seeds", seeds)) if v is not None})


def provenance(inputs=None, seeds=None) -> dict:
    """The provenance block: package, version, git_commit, git_dirty, created_utc (ISO 8601),
    python, platform, jax, jaxlib, numpy, scipy versions, command_line (when run by ``vcb``),
    inputs (what made the result, JSON-able; e.g. the TOML-equivalent scenario), seeds (the
    random seeds, e.g. {"roughness": 0}) and units (``UNITS``)."""
    commit, dirty = git_commit()
    block = {
        "package": _PACKAGE, "version": package_version(), "git_commit": commit, "git_dirty": dirty,
        "created_utc": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds").replace("+00:00", "Z"),
        "python": sys.version.split()[0], "platform": platform.platform(),
        **{lib: _version_of(lib) for lib in ("jax", "jaxlib", "numpy", "scipy")},
    }
    if "command_line" in _context:
        block["command_line"] = ["vcb", *map(str, _context["command_line"])]
    inputs = _context.get("inputs") if inputs is None else inputs
    seeds = _context.get("seeds") if seeds is None else seeds
    if inputs is not None:
        block["inputs"] = inputs
    if seeds is not None:
        block["seeds"] = seeds
    block["units"] = dict(UNITS)
    return block
