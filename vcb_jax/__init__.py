"""vcb_jax: differentiable vehicle-crossing simulator for slip composite girder bridges."""

import os as _os
import signal as _signal
import sys as _sys

if _sys.argv[:1] == ["-m"] or _os.path.basename(_sys.argv[0] if _sys.argv else "") in ("vcb", "vcb.exe"):
    # Imported to run the ``vcb`` command (console script, or ``python -m vcb_jax``): until the CLI
    # installs its handlers, SIGINT/SIGTERM end the process at once, as nothing is written yet;
    # a KeyboardInterrupt raised while JAX imports can land in a gc callback that swallows it.
    def _exit_at_once(signum, frame):
        _os.write(2, f"vcb: interrupted ({_signal.Signals(signum).name}) while starting\n".encode())
        _os._exit(128 + signum)

    for _sig in (_signal.SIGINT, _signal.SIGTERM):
        _signal.signal(_sig, _exit_at_once)

from vcb_jax import xla_flags  # noqa: E402
from vcb_jax.provenance import package_version as _package_version  # noqa: E402

__version__ = _package_version()
"""The installed distribution's version (pyproject.toml's for an uninstalled source tree)."""

xla_flags.compile_loops_whole()  # before anything starts JAX's CPU client

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

from vcb_jax.fe.modal import buckling_load, mode_shapes, natural_frequencies  # noqa: E402
from vcb_jax.model import Bridge, Profile, Section, Vehicle  # noqa: E402
from vcb_jax.vehicles import HalfCar, QuarterCar, Tandem  # noqa: E402

__all__ = ["Section", "Bridge", "Vehicle", "QuarterCar", "HalfCar", "Tandem", "Profile",
           "natural_frequencies", "buckling_load", "mode_shapes"]
from vcb_jax.crossing.simulate import Response, simulate  # noqa: E402

__all__ += ["simulate", "Response"]
from vcb_jax.identification.identify import identify_frequencies  # noqa: E402

__all__ += ["identify_frequencies"]

# Subpackages and the modules a user reaches as attributes (``vcb.montecarlo.run``,
# ``vcb.noise.add_signal_noise``), imported on first use so that ``import vcb_jax`` stays light.
_LAZY = {
    "fe": "vcb_jax.fe", "crossing": "vcb_jax.crossing", "roads": "vcb_jax.roads",
    "identification": "vcb_jax.identification", "inverse": "vcb_jax.inverse",
    "montecarlo": "vcb_jax.montecarlo", "plotting": "vcb_jax.plotting",
    "studies": "vcb_jax.studies", "presets": "vcb_jax.presets", "cli": "vcb_jax.cli",
    "noise": "vcb_jax.roads.noise", "roughness": "vcb_jax.roads.roughness",
    "identify": "vcb_jax.identification.identify", "fit": "vcb_jax.inverse.fit",
    "plots": "vcb_jax.plotting.plots", "paper": "vcb_jax.studies.paper",
}


def __getattr__(name):
    if name in _LAZY:
        import importlib

        return importlib.import_module(_LAZY[name])
    raise AttributeError(f"module 'vcb_jax' has no attribute {name!r}")
