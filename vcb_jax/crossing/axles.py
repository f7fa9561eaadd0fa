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
from vcb_jax.crossing.schemes import scheme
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


def _rows(c, X):
    return c[0] * X[0] + c[1] * X[1] + c[2] * X[2]


def _advance(adv, X, u_tau):
    return jnp.stack([adv[i, 0] * X[0] + adv[i, 1] * X[1] + adv[i, 2] * X[2] + adv[i, 3] * u_tau
                      for i in range(3)])


def _step(c, X: AxleState, inp: AxleInputs):
    """One collocation step of the coupled system: (state at t + dt, outputs at t)."""
    phi_elem, inv_d, damping, phi_p, Gv, Ec, kt, ct, W, pc, pb, adv, A1, M, C = c
    pe = phi_elem[inp.e]                               # (n_a, 4, m)
    phc = jnp.einsum("ji,jim->jm", inp.nn, pe)         # (n_a, m)
    phx = jnp.einsum("ji,jim->jm", inp.nx, pe)
    cq, bq = _rows(pc, X.q), _rows(pb, X.q)
    qh = inv_d * (cq + damping * bq)                   # q at tau without contact forces
    cy, by = _rows(pc, X.y), _rows(pb, X.y)
    hy = M @ cy + C @ by
    yh = Gv @ hy                                       # vehicle at tau without tyre forces
    bz = _rows(pb, X.z)
    Bc = (phc * inv_d) @ phc.T
    Bx = (phx * inv_d) @ phc.T
    kappa = kt + A1 * ct
    Gc = Ec.T @ Gv @ Ec
    A = kappa[:, None] * (Bc + inp.rho) + (ct * inp.v)[:, None] * Bx
    rhs = (kappa * (phc @ qh - Ec.T @ yh) + kt * inp.r
           + ct * (-(phc @ bq) - bz + Ec.T @ by + inp.v * (phx @ qh) + inp.v * inp.dr))
    n_a = kt.shape[0]
    s = jnp.linalg.solve(jnp.eye(n_a) + A + kappa[:, None] * Gc, rhs - A @ W)
    S = s + W
    q_tau = qh - inv_d * (phc.T @ S)
    y_tau = yh + Gv @ (Ec @ s)
    z_tau = -inp.rho @ S
    Xn = AxleState(_advance(adv, X.q, q_tau), _advance(adv, X.y, y_tau), _advance(adv, X.z, z_tau))
    return Xn, (X.y, X.q @ phi_p.T)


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
    pc, pb = sch.predictor_rows
    inv_d = 1.0 / (cm.omega2 + A0 + A1 * cm.damping)
    M, K, C = vm.mass, vm.stiffness, vm.damping
    Gv = jnp.linalg.inv(A0 * M + A1 * C + K)
    n_v, n_a = M.shape[0], off.shape[0]
    Ec = jnp.zeros((n_v, n_a)).at[jnp.array(vm.contact_dof), jnp.arange(n_a)].set(1.0)
    kt, ct = vm.tyre_stiffness, vm.tyre_damping
    phi_p = probe_shapes(cm, probes)
    consts = (cm.phi_elem, inv_d, cm.damping, phi_p, Gv, Ec, kt, ct, vm.static_load, pc, pb,
              sch.advance_rows, A1, M, C)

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
