"""The memory a run will need, estimated before it starts, and the budget it must fit in.

``estimate`` sizes a run from its shapes alone (time steps, modes, FE degrees of freedom,
probes, samples per batch, road-profile points and harmonics, spectrum length), with the
per-item costs of the arrays XLA allocates for them (``tests/test_sizing.py`` compares the
crossing and the harmonic road synthesis with the compiled programs' buffer sizes). ``require``
refuses a run whose estimate exceeds the budget with a ValueError that states both, before
any array is allocated. The budget is half of the machine's physical memory unless raised or
lowered by ``set_memory_budget`` (the CLI's ``--memory-budget GB``) or the environment
variable ``VCB_MEMORY_BUDGET_GB``. Imports nothing of the package.
"""

from __future__ import annotations

import math
import os
from typing import NamedTuple

__all__ = ["Estimate", "estimate", "require", "memory_budget", "set_memory_budget",
           "physical_memory", "MemoryBudgetError", "DEFAULT_FRACTION", "ENV"]

DEFAULT_FRACTION = 0.5
"""Default budget: this fraction of the machine's physical memory."""

ENV = "VCB_MEMORY_BUDGET_GB"
"""Environment variable that sets the budget, GB (1e9 bytes)."""

# Bytes per item, from the compiled programs' buffers (XLA memory analysis, float64):
CROSSING_STEP = 8 * 24          # per time step: contact path, shapes, road, force, outputs
CROSSING_STEP_PROBE = 8 * 5     # per time step and probe: displacement, velocity, acceleration
MODAL_DENSE = 8 * 16            # per (FE dof)^2: K, M, K_G, C, eigenvectors and eigh workspace
HARMONIC = 8 * 4                # per harmonic and (block + block count): phases, factors, products
FFT_POINT = 8 * 8               # per FFT point of a road (complex spectrum, r, slope, comb)
SPECTRUM_POINT = 8 * 5          # per FFT point of an identified record (padded input, spectrum)

_override: float | None = None


class MemoryBudgetError(ValueError):
    """A run whose estimated memory exceeds the budget (the message states both)."""


class Estimate(NamedTuple):
    """Estimated memory of a run: ``parts`` (name, bytes) and their ``total`` in bytes."""

    parts: tuple

    @property
    def total(self) -> int:
        return int(sum(b for _, b in self.parts))

    def describe(self) -> str:
        """'X GB (part a GB, part b GB, ...)', the largest parts first."""
        big = sorted(((n, b) for n, b in self.parts if b), key=lambda p: -p[1])
        return f"{_gb(self.total)} (" + ", ".join(f"{n} {_gb(b)}" for n, b in big[:4]) + ")"


def _gb(n) -> str:
    return f"{n / 1e9:.3g} GB"


def estimate(*, n_steps: int = 0, n_modes: int = 0, n_dof: int = 0, n_probes: int = 1,
             batch: int = 1, profile_points: int = 0, n_harmonics: int = 0,
             road_method: str = "fft", spectrum_points: int = 0) -> Estimate:
    """The memory of a run from its shapes, bytes (the one estimator every entry point calls).

    Args:
        n_steps: samples of one record (time steps + 1); n_modes: modal coordinates kept;
        n_dof: free FE degrees of freedom (the dense modal analysis is n_dof^2);
        n_probes: bridge probes recorded; batch: records computed at once (vmapped samples);
        profile_points: road grid points of one profile (0: no road drawn);
        n_harmonics: harmonics of the "harmonic" synthesis; road_method: "fft" or "harmonic";
        spectrum_points: FFT length of one identified record (0: no identification).
    Returns:
        Estimate with the parts "modal analysis", "crossing", "road profile", "spectrum".
    """
    n_steps, n_modes, n_dof = int(n_steps), int(n_modes), int(n_dof)
    per_step = CROSSING_STEP + CROSSING_STEP_PROBE * max(int(n_probes), 0)
    crossing = n_steps * per_step + 24 * (n_modes + 2) * math.ceil(n_steps / 32) + 32 * n_dof * n_modes
    road = 0
    if profile_points:
        p = int(profile_points)
        if road_method == "harmonic":
            block = max(1, math.isqrt(p))
            road = HARMONIC * int(n_harmonics) * (block + math.ceil(p / block))
        else:
            road = FFT_POINT * (1 << max(2, (p - 1).bit_length()))
    b = max(int(batch), 1)
    return Estimate((("modal analysis", MODAL_DENSE * n_dof**2), ("crossing", b * crossing),
                     ("road profile", b * road), ("spectrum", b * SPECTRUM_POINT * int(spectrum_points))))


CGROUP_LIMITS = ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes")
"""Where a container's memory limit is read (cgroup v2, v1); "max" or a huge value: none."""


def physical_memory() -> int | None:
    """The memory this process may use, bytes: the machine's physical memory, or a
    container's smaller cgroup limit (None where the OS says neither)."""
    try:
        phys = int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, ValueError, OSError):
        phys = None
    for path in CGROUP_LIMITS:
        try:
            with open(path) as f:
                limit = int(f.read().strip())
        except (OSError, ValueError):
            continue
        if phys is None or limit < phys:
            phys = limit
    return phys


def set_memory_budget(gb: float | None) -> None:
    """Set the budget to ``gb`` GB (1e9 bytes, finite, > 0), or None for the default."""
    global _override
    if gb is not None and not (isinstance(gb, (int, float)) and not isinstance(gb, bool)
                               and math.isfinite(gb) and gb > 0):
        raise ValueError(f"memory budget = {gb!r} GB is out of range; allowed: > 0 (finite)")
    _override = None if gb is None else float(gb)


def memory_budget() -> tuple[int, str]:
    """(budget in bytes, where it comes from): ``set_memory_budget``, then ``VCB_MEMORY_BUDGET_GB``,
    then ``DEFAULT_FRACTION`` of the physical memory (8 GB where unknown)."""
    if _override is not None:
        return int(_override * 1e9), "--memory-budget"
    env = os.environ.get(ENV)
    if env:
        try:
            v = float(env)
        except ValueError:
            raise ValueError(f"{ENV} = {env!r} is not a number; allowed: GB > 0") from None
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{ENV} = {env!r} is out of range; allowed: GB > 0 (finite)")
        return int(v * 1e9), ENV
    phys = physical_memory()
    if phys is None:
        return int(8e9), "default (physical memory unknown)"
    return int(DEFAULT_FRACTION * phys), f"{DEFAULT_FRACTION:g} of this machine's {_gb(phys)}"


def require(est: Estimate, what: str, hint: str = "") -> Estimate:
    """``est`` if its total fits the budget, else a MemoryBudgetError (a ValueError) naming
    ``what``, the estimate, the budget and how to change either (``hint``: the caller's)."""
    budget, source = memory_budget()
    if est.total > budget:
        raise MemoryBudgetError(
            f"{what} needs about {est.describe()}, over the memory budget {_gb(budget)} ({source})"
            + (f"; {hint}" if hint else "") + "; raise the budget with --memory-budget GB "
            f"(or {ENV}) only if the machine has the memory")
    return est
