"""Writing results without losing data: atomic files and output folders that a run owns.

Every file is written to a temporary name in its destination folder and renamed into place
(``os.replace`` is atomic on one file system), so a reader, a full disk or an interrupt never
leaves a truncated file where a complete one was. ``OutputFolder`` adds what a command run needs:

* it is checked before any work starts (a folder, or creatable; writable; no input of the run
  at a path the run writes);
* the run's files are staged in a hidden folder inside it and moved into place together by
  ``commit``, with SIGINT and SIGTERM held back meanwhile, so the folder holds the previous
  complete run or the new complete run, never a mix;
* the main JSON lists the files the run owns (``files``, relative names): a rerun removes the
  files of the previous run's list that it did not write again (no stale figures), and never
  touches a file it does not own.

It imports nothing of the package but ``provenance`` (which imports nothing of it).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import signal
import tempfile
import threading
from collections.abc import Iterable
from pathlib import Path

__all__ = ["jsonable", "atomic_write", "write_json", "write_text", "write_npz", "write_csv",
           "OutputFolder", "OutputError",
           "deferred_signals", "discard_unfinished"]

STAGING_PREFIX = ".vcb-staging-"

_UNFINISHED: set[Path] = set()
"""Temporary files and staging folders being written now (``discard_unfinished``)."""


def discard_unfinished() -> None:
    """Remove every temporary file and staging folder not yet renamed into place: what a
    process that is about to end at once (an interrupt) would otherwise leave behind."""
    for path in list(_UNFINISHED):
        if path.is_dir():
            shutil.rmtree(path, ignore_errors=True)
        else:
            with contextlib.suppress(FileNotFoundError):
                path.unlink()
        _UNFINISHED.discard(path)


class OutputError(ValueError):
    """An output folder that cannot be used (the message names the path and the reason)."""


def jsonable(obj, *, allow_nan: bool = False):
    """``obj`` as JSON types, recursively: mappings as dicts with str keys, lists, tuples and
    sets as lists, arrays and NumPy scalars as (nested lists of) Python numbers, str, int, bool
    and None as they are, anything else as its str. Non-finite floats become None unless
    ``allow_nan`` (then ``json`` writes them as NaN/Infinity, which strict readers refuse)."""
    if obj is None or isinstance(obj, (str, bool, int)):
        return obj
    if isinstance(obj, float):
        return float(obj) if allow_nan or math.isfinite(obj) else None
    if hasattr(obj, "items"):
        return {str(k): jsonable(v, allow_nan=allow_nan) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, set, frozenset)):
        return [jsonable(v, allow_nan=allow_nan) for v in obj]
    if hasattr(obj, "tolist") and not isinstance(obj, bytes):
        import numpy as np

        return jsonable(np.asarray(obj).tolist(), allow_nan=allow_nan)
    return str(obj)


def atomic_write(path, write) -> Path:
    """Call ``write(tmp_path)`` to make the file at a temporary path beside ``path``, then
    rename it to ``path``; on any error or interrupt the temporary file is removed and ``path``
    keeps its previous content. Returns ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    tmp = Path(tmp)
    _UNFINISHED.add(tmp)
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    finally:
        _UNFINISHED.discard(tmp)
    return path


def write_text(path, text: str) -> Path:
    """Write ``text`` (UTF-8) atomically."""
    return atomic_write(path, lambda p: p.write_text(text, encoding="utf-8"))


def write_json(path, payload, *, stamp: bool = False) -> Path:
    """Write ``jsonable(payload, allow_nan=True)`` as indented JSON atomically (non-finite
    floats are kept: records read back with ``json.loads`` see NaN where a value is missing).
    stamp: a dict without a ``"provenance"`` key gets one (``vcb_jax.provenance.provenance()``);
    every result the package writes is stamped."""
    from vcb_jax import provenance

    if stamp and isinstance(payload, dict) and provenance.KEY not in payload:
        payload = {**payload, provenance.KEY: provenance.provenance()}
    return write_text(path, json.dumps(jsonable(payload, allow_nan=True), indent=2) + "\n")


def write_npz(path, arrays: dict, *, compressed: bool = True) -> Path:
    """Write ``arrays`` (name -> array) as an NPZ archive atomically (through an open file,
    so NumPy does not append ``.npz`` to the temporary name)."""
    import numpy as np

    def write(tmp):
        with open(tmp, "wb") as f:
            (np.savez_compressed if compressed else np.savez)(f, **arrays)

    return atomic_write(path, write)


def write_csv(path, columns, header: str) -> Path:
    """Write the 2-D array ``columns`` as comma-separated text under the one-line ``header``
    atomically."""
    import numpy as np

    return atomic_write(path, lambda tmp: np.savetxt(tmp, columns, delimiter=",", header=header,
                                                     comments=""))


@contextlib.contextmanager
def deferred_signals(signums=(signal.SIGINT, signal.SIGTERM)):
    """Hold back ``signums`` inside the block and deliver them after it (main thread only;
    elsewhere the block runs as it is)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught = []
    previous = {s: signal.signal(s, lambda signum, frame: caught.append(signum)) for s in signums}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        for s in caught[:1]:
            signal.raise_signal(s)


class OutputFolder:
    """The output folder of one command run.

    Args:
        path: the folder (created when absent).
        main: the run's main JSON, relative to ``path`` (e.g. "identify.json"); its ``files``
            list is the manifest of what the run owns.
        inputs: files the run reads; refused when one lies at a path the run may write.
        writes: the relative names the run may write (checked against ``inputs`` up front, and
            refused when a file that the previous run did not own lies there: a run never
            replaces a file it does not own).

    Raises OutputError (a ValueError) when the folder cannot be used; nothing is written then.
    """

    def __init__(self, path, main: str, *, inputs: Iterable = (), writes: Iterable[str] = ()):
        self.path = Path(path)
        self.main = main
        p = self.path
        if p.exists() and not p.is_dir():
            raise OutputError(f"--out {p}: exists and is not a folder")
        parent = next((a for a in (p, *p.parents) if a.exists()), Path("."))
        if not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK):
            raise OutputError(f"--out {p}: {parent} is not writable")
        outputs = {(p / name).resolve() for name in (main, *writes)}
        for f in inputs:
            if f is not None and Path(f).resolve() in outputs:
                raise OutputError(f"--out {p}: the input {f} lies at a path this run writes; "
                                  "choose another --out")
        owned = set(self.previous_files())
        for name in writes:
            if name not in owned and (p / name).exists():
                raise OutputError(f"--out {p}: {p / name} exists and is not a file of a previous run "
                                  f"(not listed in {main}); move it or choose another --out")
        self._staged: dict[str, Path] = {}
        self._kept: set[str] = set()
        self._staging: Path | None = None

    def previous_files(self) -> list[str]:
        """The files the previous run in this folder owned (its main JSON's ``files``)."""
        try:
            listed = json.loads((self.path / self.main).read_text()).get("files", [])
        except (OSError, ValueError, AttributeError):
            return []
        names = []
        for f in listed if isinstance(listed, list) else []:
            name = Path(str(f))
            if name.is_absolute() or ".." in name.parts:  # older runs listed paths
                with contextlib.suppress(ValueError):
                    name = name.resolve().relative_to(self.path.resolve())
            if not name.is_absolute() and ".." not in name.parts:
                names.append(str(name))
        return names

    def staging_folder(self) -> Path:
        """The hidden folder this run's files are written into before ``commit`` (created on
        first use); a file a library call writes there is part of the run (``commit``)."""
        if self._staging is None:
            self.path.mkdir(parents=True, exist_ok=True)
            self._staging = Path(tempfile.mkdtemp(prefix=STAGING_PREFIX, dir=self.path))
            _UNFINISHED.add(self._staging)
        return self._staging

    def keep(self, name: str) -> bool:
        """Keep the previous run's file ``name`` as part of this run (listed in the manifest,
        not rewritten, not removed as stale); False (nothing kept) when it is not there."""
        if not (self.path / name).is_file():
            return False
        self._kept.add(name)
        return True

    def stage(self, name: str) -> Path:
        """A path in the staging folder for the output ``name`` (relative to the folder)."""
        target = self.staging_folder() / name
        target.parent.mkdir(parents=True, exist_ok=True)
        self._staged[name] = target
        return target

    def write_json(self, name: str, payload) -> str:
        """Stage ``payload`` as the JSON file ``name``; returns the name."""
        write_json(self.stage(name), payload, stamp=True)
        return name

    def write_text(self, name: str, text: str) -> str:
        """Stage ``text`` as the file ``name``; returns the name."""
        write_text(self.stage(name), text)
        return name

    def save_figure(self, fig, name: str, dpi: int = 110) -> str:
        """Stage the matplotlib figure ``fig`` as the PNG ``name``; returns the name."""
        fig.savefig(self.stage(name), dpi=dpi)
        return name

    def commit(self, payload: dict) -> list[Path]:
        """Write the main JSON (``payload`` plus ``files``: every staged and kept name and
        itself, and ``provenance``), move every staged file into place, then remove the
        previous run's files that this run neither wrote nor kept; SIGINT/SIGTERM wait until it
        is done. Returns the final paths."""
        if self._staging is not None:  # files written into the staging folder directly
            for f in self._staging.rglob("*"):
                if f.is_file():
                    self._staged.setdefault(f.relative_to(self._staging).as_posix(), f)
        names = sorted(n for n in self._staged if n != self.main)
        kept = sorted(self._kept - set(names) - {self.main})
        payload = dict(payload, files=[*sorted(names + kept), self.main])
        self.write_json(self.main, payload)
        stale = set(self.previous_files()) - set(payload["files"])
        with deferred_signals():
            for name in names:
                dest = self.path / name
                dest.parent.mkdir(parents=True, exist_ok=True)
                os.replace(self._staged[name], dest)
            os.replace(self._staged[self.main], self.path / self.main)  # last: the run is complete
            for name in stale:
                with contextlib.suppress(FileNotFoundError, IsADirectoryError):
                    (self.path / name).unlink()
            self.discard()
        return [self.path / n for n in payload["files"]]

    def discard(self) -> None:
        """Remove the staging folder (what was staged and not committed)."""
        if self._staging is not None:
            shutil.rmtree(self._staging, ignore_errors=True)
            _UNFINISHED.discard(self._staging)
            self._staging = None
        self._staged = {}
        self._kept = set()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.discard()
        return False
