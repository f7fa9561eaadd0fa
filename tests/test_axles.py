"""Multi-axle vehicles and the multi-contact crossing kernel (crossing.axles)."""

import jax
import numpy as np
import pytest

import vcb_jax as vcb
from vcb_jax import presets
from vcb_jax.crossing.reference import crossing_numpy
from vcb_jax.crossing.reference_axles import crossing_axles_numpy
from vcb_jax.crossing.simulate import simulate
from vcb_jax.roads.roughness import iso8608
from vcb_jax.vehicles import HalfCar, QuarterCar, Tandem, axle_offsets

# ---------------------------------------------------------------------------------------------
# The modal multi-contact kernel against the direct coupled FE oracle (reference_axles)
#
# Oracle: crossing_axles_numpy assembles, at every step, the full coupled system over all free
# FE DOFs of the girder and all vehicle DOFs and solves it for every displacement at once; the
# kernel works in modal coordinates and eliminates the vehicle and the tyre forces. Keeping
# every mode, both solve the same discrete equations (the modal basis is an exact change of
# variables, docs/theory.md §3), so they differ by roundoff only, dominated by the dense
# symmetric eigensolver: eigenvalue errors ~ eps * lambda_max, i.e. relative errors in the
# lowest modes up to eps * lambda_max / lambda_min = 9e-10 for the 20-element yang2004 girder
# (lambda_max / lambda_min = 4.1e6). Measured (max |difference| / max |oracle|): vehicle
# acceleration and contact force 8e-13 to 1.3e-11, mid-span bridge acceleration 1.4e-10
# (Wilson) and 4.4e-10 (Newmark, which does not damp the high modes). The bound
# 5e-9 is that roundoff scale with margin for other LAPACK builds; any modelling difference
# (a contact, damper, road, initial-state or timing term) shows at 1e-4 or more.
# ---------------------------------------------------------------------------------------------

TOL = 5e-9
SPAN = 25.0  # yang2004
DT = 5e-3
APPROACH = 3.0


def _rel_max(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def _half_car(**kw):
    base = dict(body_mass=8000.0, pitch_inertia=3e4, axle_positions=(3.0, -1.0, -2.5),
                axle_masses=(500.0, 700.0, 700.0), suspension_stiffness=(3e5, 6e5, 6e5),
                suspension_damping=(5e3, 8e3, 8e3), tyre_stiffness=(1.5e6, 3e6, 3e6),
                tyre_damping=(500.0, 800.0, 800.0), speed=12.0)
    return HalfCar(**(base | kw))


# (a) an accelerating quarter car run past its exit (free vibration, the axle back on the
# road), Wilson-theta; (b, c) a braking tandem of a three-axle half car and a 1-DOF vehicle,
# Newmark, until every axle is on the bridge. Together they exercise every term of the
# coupled step. The half car is checked inside the tandem (its DOFs come first, and both go
# through the same vehicle_matrices and kernel): one XLA compile of the crossing fewer.
CASES = {
    "quarter-car": (QuarterCar(body_mass=1000.0, axle_mass=120.0, suspension_stiffness=4e4,
                               suspension_damping=2e3, tyre_stiffness=5e5, tyre_damping=300.0,
                               speed=10.0, acceleration=0.5), 2.8, "wilson"),
    "tandem-half-car-3-axles": (Tandem(vehicles=(_half_car(acceleration=-1.0),
                                                 vcb.Vehicle.from_damping_ratio(1200.0, 5e5, 0.1, speed=12.0)),
                                       gaps=(3.0,)), 1.6, "newmark"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_modal_kernel_equals_direct_fe(case):
    vehicle, t_end, integrator = CASES[case]
    bridge = presets.yang2004().bridge
    rear = float(np.max(axle_offsets(vehicle)))
    start = -(APPROACH + rear) - 1.0
    road = iso8608(jax.random.PRNGKey(7), "B", 50.0 - start, start=start)
    res = simulate(bridge, vehicle, DT, probes=(SPAN / 2,), roughness=road, approach=APPROACH,
                   t_end=t_end, integrator=integrator)
    n_t = res.t.shape[0]
    ref = crossing_axles_numpy(bridge, vehicle, DT, n_steps=n_t, probes=(SPAN / 2,), roughness=road,
                               approach=APPROACH, integrator=integrator)
    assert ref["finite"] and bool(res.finite)
    n_a = len(axle_offsets(vehicle))
    assert np.shape(res.contact_force) == ref["contact_force"].shape == (n_t, n_a)
    np.testing.assert_allclose(np.asarray(res.x), ref["x"], rtol=0, atol=1e-12)
    assert np.all(ref["x"][-1] > 0)  # every axle has reached the bridge
    for key in ("vehicle_acc", "contact_force", "bridge_acc"):
        assert _rel_max(getattr(res, key), ref[key]) < TOL, key


def test_direct_fe_oracles_agree_for_one_contact():
    """The coupled oracle with a 1-DOF Vehicle is the single-contact oracle (reference.crossing_numpy),
    which eliminates the vehicle and the contact force instead. No eigen-decomposition on
    either side: they differ by the roundoff of a dense LU against a banded Cholesky solve of
    the same badly scaled system (the near-rigid slip DOFs), measured 1e-13 (vehicle, contact
    force) to 2e-11 (bridge acceleration); the bound 1e-9 keeps a 50x margin, far below the
    1e-4 of any modelling difference."""
    bridge = presets.yang2004().bridge
    vehicle = vcb.Vehicle.from_damping_ratio(1200.0, 5e5, 0.1, speed=10.0, acceleration=0.8)
    road = iso8608(jax.random.PRNGKey(3), "C", 40.0)
    n_t = 300
    a = crossing_axles_numpy(bridge, vehicle, DT, n_steps=n_t, probes=(SPAN / 2, 6.0), roughness=road)
    b = crossing_numpy(bridge, vehicle, DT, n_steps=n_t, probes=(SPAN / 2, 6.0), roughness=road)
    for key in ("vehicle_disp", "vehicle_acc", "contact_force"):
        assert _rel_max(a[key][:, 0], b[key]) < 1e-9, key
    for key in ("bridge_disp", "bridge_acc"):
        assert _rel_max(a[key], b[key]) < 1e-9, key
