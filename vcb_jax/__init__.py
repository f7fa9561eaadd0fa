"""vcb_jax: differentiable vehicle-crossing simulator for slip composite girder bridges."""

from . import xla_flags

xla_flags.compile_loops_whole()  # before anything starts JAX's CPU client

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

from .model import Bridge, Profile, Section, Vehicle  # noqa: E402
from .modal import buckling_load, mode_shapes, natural_frequencies  # noqa: E402

__all__ = ["Section", "Bridge", "Vehicle", "Profile", "natural_frequencies", "buckling_load",
           "mode_shapes"]
from .simulate import Response, simulate  # noqa: E402

__all__ += ["simulate", "Response"]
from .identify import identify_frequencies  # noqa: E402

__all__ += ["identify_frequencies"]
