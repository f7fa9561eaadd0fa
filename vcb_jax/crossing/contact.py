"""The modal bridge as a moving contact sees it, and the road under the contact.

``ContactModel`` holds what a crossing needs of the bridge: the modal frequencies and damping,
the mode shapes at each element's DOFs (gathered under the wheel each step) and the residual
flexibility of the omitted modes (docs/theory.md §3).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from vcb_jax.fe.assembly import locate, mesh
from vcb_jax.fe.modal import modes
from vcb_jax.model import Bridge, Profile

__all__ = ["ContactModel", "contact_model", "residual_flexibility", "contact_shapes", "probe_shapes", "profile_at"]


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class ContactModel:
    """Modal bridge as seen by a moving contact.

    omega2: (m,) squared circular frequencies, 1/s^2; damping: (m,) 2 zeta omega, 1/s;
    phi_elem: (n_el, 4, m) mode shapes at each element's (w1, phi1, w2, phi2) (0 at supports);
    rho_elem: (n_el, 4, 4) residual flexibility blocks of the omitted modes, m/N;
    node_x: (n_nodes,) m; lengths: (n_el,) m.
    """

    omega2: jax.Array
    damping: jax.Array
    phi_elem: jax.Array
    rho_elem: jax.Array
    node_x: jax.Array
    lengths: jax.Array


def contact_model(bridge: Bridge, n_modes: int | None = None, correction: bool = True) -> ContactModel:
    """Modal contact model keeping the lowest ``n_modes`` (None: all) modes.

    Args:
        correction: add the omitted modes' static flexibility at the contact (ignored, and
            exactly zero, when every mode is kept).
    """
    ms = mesh(bridge)
    md = modes(bridge)
    m = ms.n_free if n_modes is None else n_modes
    shapes = md.shapes[:, :m]
    pad = jnp.concatenate([shapes, jnp.zeros((1, m))])  # row n_free = support (zero)
    phi_elem = pad[ms.element_free]
    if correction and m < ms.n_free:
        flex = _flexibility(md, m)
        ef = ms.element_free
        rho_elem = flex[ef[:, :, None], ef[:, None, :]]
    else:
        rho_elem = jnp.zeros((ms.lengths.size, 4, 4))
    return ContactModel(omega2=md.omega[:m] ** 2, damping=md.damping[:m], phi_elem=phi_elem,
                        rho_elem=rho_elem, node_x=jnp.asarray(ms.node_x),
                        lengths=jnp.asarray(ms.lengths))


def _flexibility(md, m):
    """(n_free + 1)^2 static flexibility of the modes above m (last row and column: supports, 0)."""
    shapes = md.shapes[:, :m]
    flex = jnp.linalg.inv(md.stiffness) - (shapes / md.omega[:m] ** 2) @ shapes.T
    return jnp.pad(0.5 * (flex + flex.T), ((0, 1), (0, 1)))


def residual_flexibility(bridge: Bridge, n_modes: int | None = None, correction: bool = True):
    """(n_free + 1, n_free + 1) static flexibility of the omitted modes between any two free
    DOFs (docs/theory.md §3), m/N, for contacts in different elements; None when every mode is
    kept or ``correction`` is off (no correction needed or wanted)."""
    ms = mesh(bridge)
    if not correction or n_modes is None or n_modes >= ms.n_free:
        return None
    return _flexibility(modes(bridge), n_modes)


def contact_shapes(cm: ContactModel, x):
    """(element index, Hermite shape functions N, dN/dx) at positions ``x`` (m)."""
    e, n, dn, _ = locate(cm.node_x, cm.lengths, x)
    return e, n, dn


def probe_shapes(cm: ContactModel, probes):
    """(n_probes, m) modal deflections at fixed bridge positions."""
    e, n, _ = contact_shapes(cm, jnp.asarray(probes, float))
    return jnp.einsum("pi,pim->pm", n, cm.phi_elem[e])


def profile_at(profile: Profile | None, x):
    """(height r, slope dr/dx) of the road at ``x`` (m), linear between the profile's samples;
    zero for a smooth road (None)."""
    if profile is None:
        return jnp.zeros_like(x), jnp.zeros_like(x)
    px = jnp.asarray(profile.x)
    dx = px[1] - px[0]
    s = jnp.clip((x - px[0]) / dx, 0.0, px.shape[0] - 1.000001)
    i = jnp.floor(s).astype(int)
    w = s - i
    r, sl = jnp.asarray(profile.r), jnp.asarray(profile.slope)
    return r[i] * (1 - w) + r[i + 1] * w, sl[i] * (1 - w) + sl[i + 1] * w
