"""Physical inputs as frozen dataclass pytrees: Section, Bridge, Vehicle, Profile.

Physical values are pytree leaves (traced: differentiable, vmappable, no recompilation when
they change); counts and span lengths are static metadata. SI units, vertical up-positive.
Validation runs in plain Python on the values that are concrete, so building these objects
inside ``jax.grad``/``jax.vmap`` (traced leaves) works.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from vcb_jax.checks import concrete_float, integer, number, real_sequence

__all__ = ["Section", "Bridge", "Vehicle", "Profile", "concrete_float", "physically_valid"]


def _check(cls_name, field, value, **bounds):
    """``checks.number`` for a dataclass field (refuses non-numbers; traced values pass)."""
    number(cls_name, field, value, **bounds)


def _pytree(cls, static):
    fields = [f.name for f in dataclasses.fields(cls)]
    data = [f for f in fields if f not in static]
    return jax.tree_util.register_dataclass(cls, data_fields=data, meta_fields=list(static))


@dataclasses.dataclass(frozen=True)
class Section:
    """Two-layer partial-interaction cross-section (layer 1 top/deck, layer 2 bottom/girder).

    Args:
        EA1, EA2: axial stiffness of the top and bottom layer, N.
        EI1, EI2: bending stiffness of each layer about its own centroid, N m^2.
        r: distance between the layer centroids, m.
        ks: slip modulus of the shear connection, N/m per m = N/m^2 (1 MPa = 1e6 N/m^2).
        m: mass per length of the whole section, kg/m.
    """

    EA1: float
    EI1: float
    EA2: float
    EI2: float
    r: float
    ks: float
    m: float

    def __post_init__(self):
        for name in ("EA1", "EI1", "EA2", "EI2", "r", "m"):
            _check("Section", name, getattr(self, name), low=0.0)
        _check("Section", "ks", self.ks, low=0.0, low_inclusive=True)

    @property
    def EI0(self):
        """Sum of the layers' own bending stiffnesses (no interaction), N m^2."""
        return self.EI1 + self.EI2

    @property
    def EAbar(self):
        """Series axial stiffness 1/(1/EA1 + 1/EA2), N."""
        return self.EA1 * self.EA2 / (self.EA1 + self.EA2)

    @property
    def EIinf(self):
        """Full-interaction bending stiffness EI0 + EAbar r^2, N m^2."""
        return self.EI0 + self.EAbar * self.r**2

    def replace(self, **changes) -> Section:
        return dataclasses.replace(self, **changes)


_pytree(Section, ())


@dataclasses.dataclass(frozen=True)
class Bridge:
    """Continuous girder of constant section, pinned (w = 0) at every span end.

    Args:
        spans: span lengths, m (static: they fix the mesh).
        section: the cross-section.
        elements_per_span: finite elements in each span (static), >= 2.
        prestress: axial compression, N (>= 0; lowers the frequencies, as in the seed paper).
        damping_ratio: Rayleigh damping ratio through modes 1 and 2, in [0, 1).
    """

    spans: tuple = (25.0,)
    section: Section = None
    elements_per_span: int = 20
    prestress: float = 0.0
    damping_ratio: float = 0.0

    def __post_init__(self):
        spans = self.spans
        if isinstance(spans, (int, float, np.integer, np.floating)) and not isinstance(spans, (bool, np.bool_)):
            spans = (spans,)
        spans = real_sequence("Bridge", "spans", spans, low=0.0, unit="m")
        object.__setattr__(self, "spans", spans)
        if self.section is not None and not isinstance(self.section, Section):
            raise ValueError(f"Bridge.section must be a Section, got {type(self.section).__name__}")
        n = integer("Bridge", "elements_per_span", self.elements_per_span, low=2)
        object.__setattr__(self, "elements_per_span", n)
        _check("Bridge", "prestress", self.prestress, low=0.0, low_inclusive=True)
        _check("Bridge", "damping_ratio", self.damping_ratio, low=0.0, low_inclusive=True, high=1.0)

    @property
    def length(self) -> float:
        """Total length, m."""
        return float(sum(self.spans))

    @property
    def n_elements(self) -> int:
        return len(self.spans) * self.elements_per_span

    @property
    def node_x(self) -> np.ndarray:
        """Node positions from the left end, m (static NumPy array)."""
        xs = [0.0]
        for L in self.spans:
            start = xs[-1]
            xs.extend(start + L * np.arange(1, self.elements_per_span + 1) / self.elements_per_span)
        return np.asarray(xs)

    @property
    def support_x(self) -> np.ndarray:
        """Positions of the supports (span ends), m."""
        return np.concatenate([[0.0], np.cumsum(self.spans)])

    def replace(self, **changes) -> Bridge:
        return dataclasses.replace(self, **changes)


_pytree(Bridge, ("spans", "elements_per_span"))


@dataclasses.dataclass(frozen=True)
class Vehicle:
    """Single-DOF sprung mass (quarter car) moving along the girder.

    Args:
        mass: body mass, kg.
        stiffness: suspension stiffness, N/m.
        damping: suspension damping, N s/m (>= 0).
        speed: speed at entry, m/s (> 0).
        acceleration: constant longitudinal acceleration, m/s^2 (default 0).
    """

    mass: float
    stiffness: float
    damping: float = 0.0
    speed: float = 10.0
    acceleration: float = 0.0

    def __post_init__(self):
        _check("Vehicle", "mass", self.mass, low=0.0)
        _check("Vehicle", "stiffness", self.stiffness, low=0.0)
        _check("Vehicle", "damping", self.damping, low=0.0, low_inclusive=True)
        _check("Vehicle", "speed", self.speed, low=0.0)
        _check("Vehicle", "acceleration", self.acceleration)

    @classmethod
    def from_damping_ratio(cls, mass, stiffness, damping_ratio, speed=10.0, acceleration=0.0):
        """Vehicle whose damping is ``damping_ratio * 2 sqrt(stiffness * mass)`` (N s/m)."""
        _check("Vehicle", "damping_ratio", damping_ratio, low=0.0, low_inclusive=True)
        _check("Vehicle", "mass", mass, low=0.0)
        _check("Vehicle", "stiffness", stiffness, low=0.0)
        c = damping_ratio * 2.0 * (stiffness * mass) ** 0.5
        return cls(mass=mass, stiffness=stiffness, damping=c, speed=speed, acceleration=acceleration)

    @property
    def frequency(self):
        """Body frequency sqrt(k/m)/(2 pi), Hz."""
        return (self.stiffness / self.mass) ** 0.5 / (2 * math.pi)

    @property
    def damping_ratio(self):
        return self.damping / (2.0 * (self.stiffness * self.mass) ** 0.5)

    def replace(self, **changes) -> Vehicle:
        return dataclasses.replace(self, **changes)


_pytree(Vehicle, ())


@dataclasses.dataclass(frozen=True)
class Profile:
    """Road profile r(x) on a uniform grid, m (up +), x measured from the bridge entry.

    Args:
        x: positions, m, uniformly spaced and increasing (a non-uniform grid is resampled
            onto a uniform one at its smallest spacing).
        r: elevation at x, m.
        slope: dr/dx at x (optional; central differences of r when omitted). The contact
            damper sees v dr/dx, so generators that know the exact derivative pass it.
    """

    x: object
    r: object
    slope: object = None

    def __post_init__(self):
        x, r, s = self.x, self.r, self.slope
        for name, a in (("x", x), ("r", r)):
            if isinstance(a, (str, bytes, bool, complex, dict, set, int, float, type(None))):
                raise ValueError(f"Profile.{name} = {a!r} is not an array ({type(a).__name__}); "
                                 "allowed: 1-D array of >= 2 finite numbers")
        arraylike = (np.ndarray, jax.Array, list, tuple)
        if not (isinstance(x, arraylike) and isinstance(r, arraylike)) or any(
                isinstance(a, jax.core.Tracer) for a in (x, r, s)):
            return  # traced or placeholder leaves (inside jit/vmap/tree ops): nothing to check
        try:
            xa, ra = np.asarray(x, dtype=float), np.asarray(r, dtype=float)
            sa = None if s is None else np.asarray(s, dtype=float)
        except (TypeError, ValueError):
            raise ValueError("Profile.x, Profile.r and Profile.slope must be arrays of real numbers, got "
                             f"{type(x).__name__}, {type(r).__name__}, {type(s).__name__}") from None
        if xa.ndim > 1:
            return  # a batch of profiles rebuilt by vmap: each member was checked on creation
        if xa.ndim != 1 or ra.shape != xa.shape or xa.size < 2:
            raise ValueError("Profile.x and Profile.r must be 1-D of equal length >= 2, "
                             f"got shapes {xa.shape} and {ra.shape}")
        if not (np.all(np.isfinite(xa)) and np.all(np.isfinite(ra))):
            raise ValueError("Profile.x and Profile.r must be finite (found NaN or inf)")
        dxs = np.diff(xa)
        if np.any(dxs <= 0):
            raise ValueError("Profile.x must be strictly increasing")
        if sa is not None and (sa.shape != xa.shape or not np.all(np.isfinite(sa))):
            raise ValueError(f"Profile.slope must be finite with the shape of x {xa.shape}, got {sa.shape}")
        if np.ptp(dxs) > 1e-9 * max(1.0, abs(xa).max()):
            grid = xa[0] + np.arange(int(np.floor((xa[-1] - xa[0]) / dxs.min())) + 1) * dxs.min()
            ra_new = np.interp(grid, xa, ra)
            sa = None if sa is None else np.interp(grid, xa, sa)
            xa, ra = grid, ra_new
            object.__setattr__(self, "x", xa)
            object.__setattr__(self, "r", ra)
        if sa is None:
            sa = np.gradient(np.asarray(self.r, dtype=float), xa)
        object.__setattr__(self, "slope", sa)

    @property
    def start(self):
        return self.x[0]

    @property
    def end(self):
        return self.x[-1]


_pytree(Profile, ())


# field -> (lower bound, bound allowed) of the constructors' checks, for ``physically_valid``
_LOWER_BOUNDS = {
    Section: {"EA1": (0.0, False), "EI1": (0.0, False), "EA2": (0.0, False), "EI2": (0.0, False),
              "r": (0.0, False), "ks": (0.0, True), "m": (0.0, False)},
    Bridge: {"prestress": (0.0, True), "damping_ratio": (0.0, True)},
    Vehicle: {"mass": (0.0, False), "stiffness": (0.0, False), "damping": (0.0, True), "speed": (0.0, False)},
}


def physically_valid(bridge, vehicle):
    """Traced bool: every leaf of ``bridge`` and ``vehicle`` finite and within the constructors'
    lower bounds (and Bridge.damping_ratio < 1). The kernel's guard for values that arrive
    traced, where the constructors cannot raise; ``bridge`` may be None (vehicle only). Leaves
    of other vehicle types are checked for finiteness only."""
    ok = jnp.array(True)
    for obj in (bridge, vehicle, None if bridge is None else bridge.section):
        if obj is None:
            continue
        for leaf in jax.tree_util.tree_leaves(obj):
            ok = ok & jnp.all(jnp.isfinite(jnp.asarray(leaf, float)))
        for field, (low, inclusive) in _LOWER_BOUNDS.get(type(obj), {}).items():
            v = jnp.asarray(getattr(obj, field), float)
            ok = ok & jnp.all(v >= low if inclusive else v > low)
    if bridge is not None:
        ok = ok & jnp.all(jnp.asarray(bridge.damping_ratio, float) < 1.0)
    return ok
