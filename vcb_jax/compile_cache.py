"""The persistent JAX compilation cache of the ``vcb`` command.

A ``vcb`` run compiles the same executables as the last run of the same scenario; with the
cache on, a second run loads them from disk instead. ``enable()`` is called by the CLI entry
only (never on ``import vcb_jax``: a library user chooses their own cache). Environment:

* ``VCB_NO_COMPILE_CACHE=1``: leave the cache off;
* ``VCB_COMPILE_CACHE_DIR``: the cache folder (default ``cache_dir()``: the user's cache
  folder, e.g. ``~/.cache/vcb_jax/jax`` on Linux).

A user who set ``jax_compilation_cache_dir`` (or ``JAX_COMPILATION_CACHE_DIR``) keeps theirs.
The folder has no size limit (JAX's limit needs the ``filelock`` package, not a dependency);
one scenario's executables (``vcb identify --preset jiubao``) take about 0.5 MB, and deleting
the folder is always safe.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

__all__ = ["enable", "cache_dir", "OPT_OUT", "DIR_VAR", "MIN_COMPILE_TIME_S"]

OPT_OUT = "VCB_NO_COMPILE_CACHE"
DIR_VAR = "VCB_COMPILE_CACHE_DIR"
MIN_COMPILE_TIME_S = 0.0
"""Executables that compiled faster than this are not cached (s). 0: cache every one; a run
compiles a few dozen small ones besides the crossing, and together they cost seconds."""


def cache_dir() -> Path:
    """The cache folder: ``$VCB_COMPILE_CACHE_DIR``, else the platform's user cache folder
    (``$XDG_CACHE_HOME`` or ``~/.cache`` on Linux, ``~/Library/Caches`` on macOS,
    ``%LOCALAPPDATA%`` on Windows) / vcb_jax / jax."""
    if os.environ.get(DIR_VAR):
        return Path(os.environ[DIR_VAR]).expanduser()
    if sys.platform == "win32":
        base = Path(os.environ.get("LOCALAPPDATA") or Path.home() / "AppData" / "Local")
    elif sys.platform == "darwin":
        base = Path.home() / "Library" / "Caches"
    else:
        base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "vcb_jax" / "jax"


def enable() -> Path | None:
    """Turn the persistent compilation cache on (before the first compilation) unless
    ``VCB_NO_COMPILE_CACHE`` is set to anything but "" or "0", or the user configured a JAX
    cache folder already. Returns the folder in use, or None when the cache stays off (also
    when the folder cannot be created: a cache is never a reason to fail)."""
    import jax

    if os.environ.get(OPT_OUT, "") not in ("", "0"):
        return None
    if jax.config.jax_compilation_cache_dir:
        return Path(jax.config.jax_compilation_cache_dir)
    path = cache_dir()
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    jax.config.update("jax_compilation_cache_dir", str(path))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_TIME_S)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return path
