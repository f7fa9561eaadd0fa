"""The crossing with several contacts: any linear vehicle (``vehicles.VehicleMatrices``).

State (``AxleState``): the m modal coordinates, the n_v vehicle DOFs and the residual
deflections z of the omitted modes under the n_a contacts, each as rows (u, v, a). Each step
of the collocation scheme solves equilibrium at tau = t + theta dt: the bridge block is
diagonal, the vehicle's collocation matrix A_v = A0 M + A1 C + K is constant (inverted once),
so eliminating both leaves one n_a x n_a system for the tyre forces (docs/theory.md §8):

    [I + diag(kappa) (B_c + rho + G_c) + diag(c_t) v B_x] s = rhs - (...) W,

B_c = Phi_c D^-1 Phi_c' and B_x = Phi_x D^-1 Phi_c' the modal compliances between contacts,
rho the n_a x n_a residual flexibility of the omitted modes, G_c = E' A_v^-1 E the vehicle's
compliance at its tyres, kappa = k_t + A1 c_t. A step costs O(m n_a^2). Axles off the bridge
ride the road profile on rigid ground (their mode shapes and rho are zero there).
Reverse mode: JAX's transpose of the scan, block-start states stored (``jax.checkpoint``).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from vcb_jax.crossing.contact import ContactModel, contact_shapes, probe_shapes, profile_at
from vcb_jax.crossing.kernel import default_block
from vcb_jax.crossing.schemes import Scheme, scheme
from vcb_jax.vehicles import VehicleMatrices

__all__ = ["AxleState", "AxleInputs", "AxleHistories", "crossing_axles", "front_position"]


class AxleState(NamedTuple):
    """State of the coupled system, each as rows (u, v, a) at the start of a step."""

    q: jax.Array  # (3, m) modal coordinates
    y: jax.Array  # (3, n_v) vehicle DOFs from static equilibrium, m (rad for pitch)
    z: jax.Array  # (3, n_a) residual deflection of the omitted modes under each contact, m


class AxleInputs(NamedTuple):
    """Per-step inputs (at t + theta dt), stacked along a leading step axis."""

    e: jax.Array    # (n_a,) element under each contact
    nn: jax.Array   # (n_a, 4) Hermite shape functions there (0 off the bridge)
    nx: jax.Array   # (n_a, 4) their x-derivatives, 1/m
    r: jax.Array    # (n_a,) road height, m
    dr: jax.Array   # (n_a,) road slope
    rho: jax.Array  # (n_a, n_a) residual flexibility between the contacts, m/N
    v: jax.Array    # () speed, m/s


class AxleHistories(NamedTuple):
    """What the scan records at the start of every step."""

    y: jax.Array       # (n_t, 3, n_v) vehicle rows
    probes: jax.Array  # (n_t, 3, n_p) bridge rows at the probes


def front_position(t, speed, acceleration, approach):
    """x of the front axle at time t: -approach + speed t + acceleration t^2 / 2, m."""
    return -approach + speed * t + 0.5 * acceleration * t**2


def _mv(A, x):
    """A @ x as a broadcast sum (XLA:CPU calls a library routine for a small dot in a loop)."""
    return jnp.sum(A * x[None, :], axis=-1)


def _solve_small(A, b):
    """A^-1 b for a small static n by unrolled elimination without pivoting: A = I + a
    compliance scaled by positive stiffnesses, whose leading minors stay away from zero."""
    n = b.shape[0]
    A = [[A[i, j] for j in range(n)] for i in range(n)]
    b = [b[i] for i in range(n)]
    for k in range(n):
        for i in range(k + 1, n):
            f = A[i][k] / A[k][k]
            A[i] = [A[i][j] - f * A[k][j] for j in range(n)]
            b[i] = b[i] - f * b[k]
    x = [None] * n
    for i in reversed(range(n)):
        x[i] = (b[i] - sum(A[i][j] * x[j] for j in range(i + 1, n))) / A[i][i]
    return jnp.stack(x)


class _Constants(NamedTuple):
    """What a step reads besides the state and its inputs (no gradient flows to the scheme)."""

    phi_elem: jax.Array  # (n_el, 4, m) mode shapes at each element's DOFs
    inv_d: jax.Array     # (m,) 1 / (omega^2 + A0 + A1 2 zeta omega)
    damping: jax.Array   # (m,) 2 zeta omega, 1/s
    phi_p: jax.Array     # (n_p, m) mode shapes at the probes
    Gv: jax.Array        # (n_v, n_v) inverse of the vehicle's collocation matrix A0 M + A1 C + K
    GvE: jax.Array       # (n_v, n_a) its columns at the tyres' DOFs
    dof: tuple           # (n_a,) tyre DOFs (static)
    kt: jax.Array        # (n_a,) tyre stiffness, N/m
    ct: jax.Array        # (n_a,) tyre damping, N s/m
    kappa: jax.Array     # (n_a,) kt + A1 ct
    base: jax.Array      # (n_a, n_a) I + diag(kappa) G_c
    W: jax.Array         # (n_a,) static loads, N
    M: jax.Array         # (n_v, n_v) vehicle mass
    C: jax.Array         # (n_v, n_v) suspension damping
    scheme: Scheme       # predictors and advance of the collocation scheme


def _step(c: _Constants, X: AxleState, inp: AxleInputs):
    """One collocation step of the coupled system: (state at t + dt, outputs at t)."""
    pe = c.phi_elem[inp.e]                             # (n_a, 4, m)
    phc = jnp.einsum("ji,jim->jm", inp.nn, pe)         # (n_a, m)
    phx = jnp.einsum("ji,jim->jm", inp.nx, pe)
    cq, bq = c.scheme.predictors(*X.q)
    qh = c.inv_d * (cq + c.damping * bq)               # q at tau without contact forces
    cy, by = c.scheme.predictors(*X.y)
    yh = _mv(c.Gv, _mv(c.M, cy) + _mv(c.C, by))        # vehicle at tau without tyre forces
    _, bz = c.scheme.predictors(*X.z)
    dof = jnp.array(c.dof)
    phd = phc * c.inv_d
    Bc = jnp.sum(phc[:, None, :] * phd[None, :, :], axis=-1)   # Phi_c D^-1 Phi_c'
    Bx = jnp.sum(phx[:, None, :] * phd[None, :, :], axis=-1)   # Phi_x D^-1 Phi_c'
    A = c.kappa[:, None] * (Bc + inp.rho) + (c.ct * inp.v)[:, None] * Bx
    wq, xq, bw = jnp.sum(phc * qh, -1), jnp.sum(phx * qh, -1), jnp.sum(phc * bq, -1)
    rhs = (c.kappa * (wq - yh[dof]) + c.kt * inp.r + c.ct * (-bw - bz + by[dof] + inp.v * (xq + inp.dr)))
    s = _solve_small(c.base + A, rhs - _mv(A, c.W))
    S = s + c.W
    q_tau = qh - c.inv_d * jnp.sum(phc * S[:, None], axis=0)
    y_tau = yh + _mv(c.GvE, s)
    z_tau = -_mv(inp.rho, S)
    Xn = AxleState(*(jnp.stack(c.scheme.advance(*X_, u)) for X_, u in ((X.q, q_tau), (X.y, y_tau), (X.z, z_tau))))
    probes = jnp.sum(X.q[:, None, :] * c.phi_p[None], axis=-1)  # (3, n_p)
    return Xn, (X.y, probes)


def crossing_axles(cm: ContactModel, flex, element_free, vm: VehicleMatrices, speed, acceleration, dt, *,
                   n_steps: int, profile=None, probes=(), approach=0.0, integrator: str = "wilson",
                   theta=1.4, block: int | None = None):
    """The multi-contact crossing kernel (pure, traceable, vmappable): no validation.

    Args:
        cm: contact model of the bridge; flex: (n_free + 1, n_free + 1) residual flexibility of
            the omitted modes over the free DOFs (last row the supports, zero), or None (every
            mode kept or no correction); element_free: (n_el, 4) free-DOF index of each
            element's DOFs (n_free at supports).
        vm: the vehicle's linear form; speed, acceleration: m/s, m/s^2 (no gradient: they fix
            the contact path).
        n_steps: samples n_t (static); approach: distance of the front axle before the bridge
            at t = 0, m (>= 0).
    Returns:
        (t (n_t,), front-axle x (n_t,), ``AxleHistories``).
    """
    dt, theta = jax.lax.stop_gradient(dt), jax.lax.stop_gradient(theta)
    sch = scheme(integrator, dt, theta)
    dt = sch.dt
    v0, a0 = jax.lax.stop_gradient(speed), jax.lax.stop_gradient(acceleration)
    approach = jax.lax.stop_gradient(approach)
    m = cm.omega2.shape[0]
    block = default_block(m) if block is None else int(block)
    n_blocks = -(-n_steps // block)
    n_pad = n_blocks * block
    t_tau = jnp.arange(n_pad, dtype=float) * dt + sch.tau
    off = jax.lax.stop_gradient(vm.offsets)
    x_tau = front_position(t_tau, v0, a0, approach)[:, None] - off[None, :]     # (n_pad, n_a)
    e, nn, nx = jax.lax.stop_gradient(contact_shapes(cm, x_tau))
    r, dr = profile_at(profile, x_tau)
    if flex is None:
        rho = jnp.zeros(x_tau.shape + x_tau.shape[-1:])
    else:
        dofs = jnp.asarray(element_free)[e]                                    # (n_pad, n_a, 4)
        blk = flex[dofs[:, :, None, :, None], dofs[:, None, :, None, :]]        # (n_pad, n_a, n_a, 4, 4)
        rho = jnp.einsum("tji,tjkil,tkl->tjk", nn, blk, nn)
    v_tau = v0 + a0 * t_tau

    A0, A1 = sch.A0, sch.A1
    inv_d = 1.0 / (cm.omega2 + A0 + A1 * cm.damping)
    M, K, C = vm.mass, vm.stiffness, vm.damping
    Gv = jnp.linalg.inv(A0 * M + A1 * C + K)
    n_v, n_a = M.shape[0], off.shape[0]
    dof = jnp.array(vm.contact_dof)
    Ec = jnp.zeros((n_v, n_a)).at[dof, jnp.arange(n_a)].set(1.0)
    kt, ct = vm.tyre_stiffness, vm.tyre_damping
    kappa = kt + A1 * ct
    consts = _Constants(phi_elem=cm.phi_elem, inv_d=inv_d, damping=cm.damping, phi_p=probe_shapes(cm, probes),
                        Gv=Gv, GvE=Gv[:, dof], dof=tuple(vm.contact_dof), kt=kt, ct=ct, kappa=kappa,
                        base=jnp.eye(n_a) + kappa[:, None] * Gv[dof][:, dof], W=vm.static_load, M=M, C=C,
                        scheme=sch)

    # at rest in static equilibrium on the road under each axle at t = 0
    x0 = front_position(0.0, v0, a0, approach) - off
    r0, dr0 = profile_at(profile, x0)
    kt_s = (Ec * kt) @ Ec.T
    y0 = jnp.linalg.solve(K + kt_s, Ec @ (kt * r0))
    ydd0 = jnp.linalg.solve(M, Ec @ (ct * v0 * dr0))
    X0 = AxleState(q=jnp.zeros((3, m)), y=jnp.stack([y0, jnp.zeros(n_v), ydd0]), z=jnp.zeros((3, n_a)))

    xs = AxleInputs(e, nn, nx, r, dr, rho, v_tau)
    xs = jax.tree_util.tree_map(lambda a: a.reshape((n_blocks, block) + a.shape[1:]), xs)

    @jax.checkpoint
    def run_block(X, inp):
        return jax.lax.scan(lambda X, i: _step(consts, X, i), X, inp)

    _, out = jax.lax.scan(run_block, X0, xs)
    out = AxleHistories(*(a.reshape((n_pad,) + a.shape[2:])[:n_steps] for a in out))
    t = jnp.arange(n_steps) * dt
    return t, front_position(t, v0, a0, approach), out
