"""Direct finite-element crossing of a multi-axle vehicle in NumPy: the oracle of ``crossing.axles``.

The classic coupled vehicle-bridge formulation, without modal coordinates and without
eliminating the tyre forces: the state is every free global DOF of the girder (w, phi, s per
node, supports removed; ``reference.fe_matrices``) followed by every vehicle DOF
(``vehicles.vehicle_matrices``), and each step assembles and solves one dense system for the
displacement of all of them at tau = t + theta dt (docs/theory.md §2, §3, §8):

    [Khat + G' H] u(tau) = M c + C b - N' W - G' s0,        Khat = K + A0 M + A1 C,

with M, C, K block-diagonal (bridge, vehicle), (c, b) the scheme's predictors, and per axle j
at x_j(tau) (N_j, dN_j/dx the Hermite shape vectors on the bridge DOFs, zero off the bridge;
e_j the unit vector of its tyre's vehicle DOF):

    G_j = [N_j, -e_j],    H_j = [kappa_j N_j + ct_j v dN_j/dx, -kappa_j e_j],   kappa = kt + A1 ct,
    s0_j = kt_j r_j + ct_j (v dr_j - G_j . b),

so that the tyre force less its static load is s = H u(tau) + s0 and the load vector is
-N' (W + s) on the bridge and +E s on the vehicle. The state is then advanced by
``Scheme.advance_rows``. Shares no code with the modal kernel beyond the FE matrices, the mesh,
the vehicle's linear form and the scheme constants.
"""

from __future__ import annotations

import numpy as np

from vcb_jax.crossing.reference import fe_matrices
from vcb_jax.crossing.schemes import scheme
from vcb_jax.fe.assembly import mesh
from vcb_jax.model import Bridge, Profile
from vcb_jax.vehicles import vehicle_matrices

__all__ = ["crossing_axles_numpy"]


def _road(road, x):
    """Road height and slope at x (m), linear between the samples of ``road`` = (x, r, slope)
    NumPy arrays of a Profile (0 when None: smooth)."""
    if road is None:
        return np.zeros_like(x), np.zeros_like(x)
    px, r, sl = road
    s = np.clip((x - px[0]) / (px[1] - px[0]), 0.0, px.size - 1.000001)
    i = np.floor(s).astype(int)
    w = s - i
    return r[i] * (1 - w) + r[i + 1] * w, sl[i] * (1 - w) + sl[i + 1] * w


def _shape_vectors(ms, pos, x):
    """(N, dN/dx) on the free DOFs, each (len(x), n_free_all), of points at x (m): the cubic
    Hermite functions of the element under each point on its (w1, phi1, w2, phi2), zero off
    the bridge and at the supports."""
    n = int(np.max(pos)) + 1
    nv, dv = np.zeros((x.size, n)), np.zeros((x.size, n))
    for k, xk in enumerate(x):
        if not ms.node_x[0] <= xk <= ms.node_x[-1]:
            continue
        e = min(max(int(np.searchsorted(ms.node_x, xk, side="right")) - 1, 0), ms.lengths.size - 1)
        l = ms.lengths[e]
        xi = min(max((xk - ms.node_x[e]) / l, 0.0), 1.0)
        hn = (1 - 3 * xi**2 + 2 * xi**3, l * (xi - 2 * xi**2 + xi**3), 3 * xi**2 - 2 * xi**3, l * (xi**3 - xi**2))
        hd = ((6 * xi**2 - 6 * xi) / l, 1 - 4 * xi + 3 * xi**2, (6 * xi - 6 * xi**2) / l, 3 * xi**2 - 2 * xi)
        for d, a, b in zip(pos[ms.element_dofs[e, [0, 1, 3, 4]]], hn, hd):
            if d >= 0:
                nv[k, d], dv[k, d] = a, b
    return nv, dv


def crossing_axles_numpy(bridge: Bridge, vehicle, dt, *, n_steps: int, probes=(), roughness: Profile | None = None,
                         approach=0.0, integrator: str = "wilson", theta=1.4) -> dict:
    """One crossing of any vehicle of ``vcb_jax.vehicles`` by the direct coupled FE method.

    Long because it is an oracle: the coupled equations written out in one piece, with a
    plain NumPy loop over the steps.

    Args:
        bridge, vehicle: the models (concrete values); the vehicle any of ``Vehicle``,
            ``QuarterCar``, ``HalfCar``, ``Tandem``.
        dt: time step, s; n_steps: samples n_t (t[k] = k dt).
        probes: bridge positions to record, m from the left end.
        roughness: road profile (covering every axle's path), or None (smooth).
        approach: distance of the front axle before the bridge at t = 0, m.
        integrator: "wilson" or "newmark"; theta: Wilson's theta.
    Returns:
        dict of NumPy arrays with the keys of ``simulate.Response``: t (n_t,), x (n_t, n_a),
        vehicle_disp/vel/acc (n_t, n_dof), contact_force (n_t, n_a) (force of each wheel on
        the deck, up +), bridge_disp/vel/acc (n_t, n_p), probes, finite.
    """
    ms = mesh(bridge)
    sch = scheme(integrator, dt, theta)
    dt, tau, A0, A1 = (float(v) for v in (sch.dt, sch.tau, sch.A0, sch.A1))
    pc, pb = np.asarray(sch.predictor_rows)
    adv = np.asarray(sch.advance_rows)
    vm = vehicle_matrices(vehicle)
    Mv, Kv, Cv = (np.asarray(a, float) for a in (vm.mass, vm.stiffness, vm.damping))
    kt, ct = np.asarray(vm.tyre_stiffness, float), np.asarray(vm.tyre_damping, float)
    off, W = np.asarray(vm.offsets, float), np.asarray(vm.static_load, float)
    v0, a0, ap = float(vehicle.speed), float(vehicle.acceleration), float(approach)
    n_t, n_a, n_v = int(n_steps), off.size, Mv.shape[0]

    kb, mb, cb, free = fe_matrices(bridge)
    n_b = free.size
    n = n_b + n_v
    pos = np.full(ms.n_dof, -1)
    pos[free] = np.arange(n_b)
    # block-diagonal coupled matrices over [bridge free DOFs, vehicle DOFs]
    M, C, K = (np.zeros((n, n)) for _ in range(3))
    for big, b, v in ((M, mb, Mv), (C, cb, Cv), (K, kb, Kv)):
        big[:n_b, :n_b], big[n_b:, n_b:] = b, v
    khat = K + A0 * M + A1 * C
    E = np.zeros((n_a, n))                                       # rows e_j on the full state
    E[np.arange(n_a), n_b + np.asarray(vm.contact_dof)] = 1.0
    kappa = kt + A1 * ct

    road = None if roughness is None else tuple(np.asarray(a, float) for a in
                                                (roughness.x, roughness.r, roughness.slope))
    probes = np.atleast_1d(np.asarray(probes, float)).reshape(-1)
    p_n, _ = _shape_vectors(ms, pos, probes)                     # (n_p, n_b)

    # initial state: bridge at rest and undeflected, vehicle in static equilibrium on the road
    r0, dr0 = _road(road, -ap - off)
    Et = E[:, n_b:].T                                            # (n_v, n_a) tyre -> DOF map
    state = np.zeros((3, n))                                     # rows u, v, a
    state[0, n_b:] = np.linalg.solve(Kv + (Et * kt) @ Et.T, Et @ (kt * r0))
    state[2, n_b:] = np.linalg.solve(Mv, Et @ (ct * v0 * dr0))

    hist = np.zeros((n_t, 3, n))
    for k in range(n_t):
        hist[k] = state
        if k == n_t - 1:
            break
        t = k * dt + tau
        v = v0 + a0 * t
        x = -ap + v0 * t + 0.5 * a0 * t**2 - off                 # (n_a,) axles at tau
        r, dr = _road(road, x)
        nb, dnb = _shape_vectors(ms, pos, x)                     # (n_a, n_b)
        N = np.zeros((n_a, n))
        N[:, :n_b] = nb
        Nx = np.zeros((n_a, n))
        Nx[:, :n_b] = dnb
        G = N - E
        H = kappa[:, None] * (N - E) + (ct * v)[:, None] * Nx
        c, b = pc @ state, pb @ state
        s0 = kt * r + ct * (v * dr - G @ b)
        u_tau = np.linalg.solve(khat + G.T @ H, M @ c + C @ b - N.T @ W - G.T @ s0)
        state = adv[:, :3] @ state + adv[:, 3:] * u_tau[None, :]

    t = np.arange(n_t) * dt
    y = hist[:, :, n_b:]
    tyre = (y[:, 2] @ Mv.T + y[:, 1] @ Cv.T + y[:, 0] @ Kv.T)[:, list(vm.contact_dof)]
    bridge_rows = hist[:, :, :n_b] @ p_n.T                       # (n_t, 3, n_p)
    finite = bool(np.all(np.isfinite(hist)))
    return dict(t=t, x=(-ap + v0 * t + 0.5 * a0 * t**2)[:, None] - off[None, :], vehicle_disp=y[:, 0],
                vehicle_vel=y[:, 1], vehicle_acc=y[:, 2], contact_force=-(W + tyre),
                bridge_disp=bridge_rows[:, 0], bridge_vel=bridge_rows[:, 1], bridge_acc=bridge_rows[:, 2],
                probes=probes, finite=finite)
