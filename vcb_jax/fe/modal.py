"""Free vibration and buckling of the girder: frequencies, mode shapes, buckling load.

All functions are differentiable with respect to every Section field and the prestress
(``jnp.linalg.eigh`` of the Cholesky-reduced problem).
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from vcb_jax import sizing
from vcb_jax.fe.assembly import condense, locate, mesh
from vcb_jax.model import Bridge, concrete_float

__all__ = ["natural_frequencies", "natural_frequencies_jit", "buckling_load", "mode_shapes", "ModeShapes", "Modes",
           "modes", "check_prestress", "check_size", "static_deflection"]


def _generalized_eigh(A, B):
    """Solve A x = lam B x for symmetric A and SPD B; x normalised so x' B x = 1."""
    L = jnp.linalg.cholesky(B)
    Linv_A = jax.scipy.linalg.solve_triangular(L, A, lower=True)
    C = jax.scipy.linalg.solve_triangular(L, Linv_A.T, lower=True)
    lam, V = jnp.linalg.eigh(0.5 * (C + C.T))
    X = jax.scipy.linalg.solve_triangular(L.T, V, lower=False)
    return lam, X


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Modes:
    """Mass-normalised modal basis of the prestressed girder on its free (w, phi) DOFs.

    omega: (n,) rad/s ascending; shapes: (n_free, n) with shapes' M shapes = I;
    damping: (n,) modal damping 2 zeta_i omega_i of the Rayleigh model, 1/s;
    stiffness: (n_free, n_free) tangent stiffness K* - P G (N/m-consistent);
    rayleigh: (alpha, beta) so that C = alpha M + beta K_T.
    """

    omega: jax.Array
    shapes: jax.Array
    damping: jax.Array
    stiffness: jax.Array
    mass: jax.Array
    rayleigh: jax.Array


@jax.jit
def modes(bridge: Bridge) -> Modes:
    """Every mode of the girder (as many as free DOFs) with its Rayleigh damping."""
    c = condense(bridge)
    kt = c.K - bridge.prestress * c.G
    lam, X = _generalized_eigh(kt, c.M)
    omega = jnp.sqrt(lam)
    zeta = bridge.damping_ratio
    alpha = 2 * zeta * omega[0] * omega[1] / (omega[0] + omega[1])
    beta = 2 * zeta / (omega[0] + omega[1])
    return Modes(omega=omega, shapes=X, damping=alpha + beta * omega**2, stiffness=kt,
                 mass=c.M, rayleigh=jnp.stack([alpha, beta]))


@jax.jit
def _buckling(bridge: Bridge):
    c = condense(bridge)
    lam, _ = _generalized_eigh(c.K, c.G)
    return lam[0]


def buckling_load(bridge: Bridge):
    """Lowest axial compression that buckles the girder, N (independent of the prestress)."""
    return _buckling(bridge)


def check_size(bridge: Bridge) -> None:
    """Raise ValueError (``sizing.MemoryBudgetError``) when the dense modal analysis of the
    bridge (n_free^2 matrices) would exceed the memory budget (``vcb_jax.sizing``)."""
    ms = mesh(bridge)
    sizing.require(sizing.estimate(n_dof=ms.n_free), "the modal analysis",
                   hint=f"{ms.n_free} degrees of freedom from Bridge.elements_per_span = "
                        f"{bridge.elements_per_span}: fewer elements lower it")


def check_prestress(bridge: Bridge) -> None:
    """Raise ValueError when the modal analysis would not fit the memory budget
    (``check_size``) or a concrete prestress reaches the buckling load."""
    check_size(bridge)
    p = concrete_float(bridge.prestress)
    if p is None or p == 0.0:
        return
    if any(concrete_float(v) is None for v in jax.tree_util.tree_leaves(bridge.section)):
        return
    pcr = float(buckling_load(bridge))
    if p >= pcr:
        raise ValueError(f"Bridge.prestress = {p:.6g} N is at or above the buckling load "
                         f"{pcr:.6g} N; allowed: 0 <= prestress < {pcr:.6g} N")


@functools.partial(jax.jit, static_argnames="n_modes")
def natural_frequencies_jit(bridge: Bridge, n_modes: int):
    """``natural_frequencies`` without validation (jitted, n_modes static; traced bridge
    leaves reuse the executable): lowest n_modes frequencies, Hz, NaN past buckling."""
    c = condense(bridge)
    lam, _ = _generalized_eigh(c.K - bridge.prestress * c.G, c.M)
    return jnp.sqrt(lam[:n_modes]) / (2 * jnp.pi)


def natural_frequencies(bridge: Bridge, n_modes: int = 4):
    """Lowest ``n_modes`` natural frequencies of the prestressed girder, Hz, ascending."""
    n_free = mesh(bridge).n_free
    if not (isinstance(n_modes, (int, np.integer)) and 1 <= n_modes <= n_free):
        raise ValueError(f"n_modes = {n_modes!r} is out of range; allowed: integer 1..{n_free}")
    check_prestress(bridge)
    return natural_frequencies_jit(bridge, int(n_modes))


@dataclasses.dataclass(frozen=True)
class ModeShapes:
    """Mode shapes sampled at the nodes, mass-normalised (deflection: m/sqrt(kg)).

    x: (n_nodes,) m; deflection, rotation, slip: (n_nodes, n_modes); frequencies: Hz.
    """

    x: np.ndarray
    frequencies: jax.Array
    deflection: jax.Array
    rotation: jax.Array
    slip: jax.Array


@functools.partial(jax.jit, static_argnames="n_modes")
def _shapes(bridge: Bridge, n_modes: int):
    ms = mesh(bridge)
    c = condense(bridge)
    lam, X = _generalized_eigh(c.K - bridge.prestress * c.G, c.M)
    X = X[:, :n_modes]
    full = jnp.zeros((ms.n_dof, n_modes)).at[ms.free].set(X).at[ms.slip].set(c.slip @ X)
    # sign convention: the largest deflection of each mode is positive
    w = full[0::3]
    sign = jnp.sign(w[jnp.argmax(jnp.abs(w), axis=0), jnp.arange(n_modes)])
    full = full * sign
    return jnp.sqrt(lam[:n_modes]) / (2 * jnp.pi), full[0::3], full[1::3], full[2::3]


def mode_shapes(bridge: Bridge, n_modes: int = 4) -> ModeShapes:
    """Deflection, rotation and slip of the lowest modes at the nodes."""
    natural_frequencies(bridge, n_modes)  # validation only
    f, w, phi, s = _shapes(bridge, int(n_modes))
    return ModeShapes(x=mesh(bridge).node_x, frequencies=f, deflection=w, rotation=phi, slip=s)


@jax.jit
def _static(bridge: Bridge, x_eval, point_x, point_f, uniform_load):
    ms = mesh(bridge)
    c = condense(bridge)
    ef = jnp.asarray(ms.element_free)
    l = jnp.asarray(ms.lengths)
    f = jnp.zeros(ms.n_free + 1)  # last entry collects the support DOFs
    e, n, _, _ = locate(ms.node_x, ms.lengths, point_x)
    f = f.at[ef[e]].add(n * point_f[:, None])
    consistent = jnp.stack([l / 2, l**2 / 12, l / 2, -(l**2) / 12], axis=1) * uniform_load
    f = f.at[ef].add(consistent)
    u = jnp.linalg.solve(c.K - bridge.prestress * c.G, f[: ms.n_free])
    e, n, _, _ = locate(ms.node_x, ms.lengths, x_eval)
    return jnp.sum(n * jnp.append(u, 0.0)[ef[e]], axis=-1)


def static_deflection(bridge: Bridge, x, *, point_loads=(), uniform_load=0.0):
    """Static deflection w(x) (m, up +) under point loads and a uniform load.

    Args:
        x: positions to evaluate, m.
        point_loads: sequence of (position m, force N up +).
        uniform_load: distributed load over the whole girder, N/m (up +).
    """
    check_prestress(bridge)
    px = jnp.asarray([p[0] for p in point_loads], float).reshape(-1)
    pf = jnp.asarray([p[1] for p in point_loads], float).reshape(-1)
    return _static(bridge, jnp.asarray(x, float), px, pf, jnp.asarray(uniform_load, float))
