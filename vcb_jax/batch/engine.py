"""The batched crossing-and-identification kernel: vmapped over samples, sharded over devices.

A batch is a static ``Plan`` (frozen and hashable: it fixes every shape and code path) and its
``Inputs`` (a NamedTuple of arrays; a field named in ``Plan.batched`` carries a leading sample
axis, the others are shared by every sample, a field left None is not used). Per sample,
``sample`` runs, in this order:

1. the sample's PRNG key (``Inputs.key``) split in three (``split_key``: road, force, signal
   noise);
2. the road: drawn from the road key (``Plan.road``, ``roughness.iso8608`` at
   ``Inputs.grade``), or given on a uniform grid (``Inputs.road_x0/road_dx/road_r/road_slope``),
   or none (smooth);
3. the interference force on the body: drawn from the force key at ``Inputs.power_dbw``
   (``Plan.draw_force``, ``noise.interference_force``), or given (``Inputs.force``), or none;
4. the crossing (``simulate.crossing`` on ``Inputs.model``, ``Inputs.vehicle``, at ``Plan.dt``
   or the sample's ``Inputs.dt``, bridge probes ``Inputs.probes``);
5. white noise on the body acceleration at ``Inputs.snr_db`` (``Plan.draw_noise``,
   ``noise.add_signal_noise``);
6. blind identification of that record (``Plan.identify``, ``identify.identify_core``; NaN
   where the crossing blew up).

``Plan.crossing = False`` skips 1-5 and identifies given records (``Inputs.record``,
``Inputs.finite``). Disturbance levels follow ``Plan.scaling`` (``disturbances.NoiseScaling``).

``executable`` compiles ``jit(shard_map(vmap(sample)))`` over a one-axis ``Mesh``
(``make_mesh``; each device runs its share of the samples, with no communication) once per
(plan, devices, input structure and shapes) and keeps it in the one cache (``cache``); ``place``
builds the global input arrays (multi-host safe: every process passes the same host values
and fills its addressable shards), ``to_host`` gathers outputs to NumPy, ``run`` does all
three. The sample axis must be a multiple of the device count.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from vcb_jax import sizing
from vcb_jax.batch.cache import executable_for
from vcb_jax.batch.disturbances import NoiseScaling
from vcb_jax.crossing.simulate import ContactModel, crossing
from vcb_jax.identification import identify as idf
from vcb_jax.model import Profile, Vehicle
from vcb_jax.roads.noise import add_signal_noise, interference_force
from vcb_jax.roads.roughness import iso8608, profile_grid

__all__ = ["AXIS", "HISTORIES", "RoadDraw", "Identify", "Plan", "Inputs", "Outputs", "sample",
           "split_key", "sample_keys", "make_mesh", "place", "executable", "to_host", "run", "check_size"]

AXIS = "samples"
"""Name of the mesh axis the samples are sharded over."""

HISTORIES = ("vehicle_acc", "vehicle_vel", "vehicle_disp", "bridge_disp", "bridge_vel", "bridge_acc")
"""Histories a plan may return (``Plan.histories``); the bridge ones at the first probe."""


@dataclasses.dataclass(frozen=True)
class RoadDraw:
    """An ISO 8608 road drawn per sample (``roughness.iso8608`` from the sample's road key)."""

    length: float                 # profile length from the entry, m
    band: tuple[float, float]     # (n_min, n_max), cycle/m
    n_harmonics: int              # harmonics per profile (method "harmonic" only)
    dx: float                     # grid spacing, m (validated: <= 1/(2 n_max))
    method: str                   # "fft" or "harmonic" (``roughness.METHODS``)

    def profile(self, key, reference_psd) -> Profile:
        """The profile of ``key`` at G_d(n0) = ``reference_psd`` (m^3; may be traced)."""
        return iso8608(key, reference_psd, self.length, band=self.band,
                       n_harmonics=self.n_harmonics, dx=self.dx, method=self.method)


@dataclasses.dataclass(frozen=True)
class Identify:
    """Blind identification inside the kernel (``identify.identify_core``)."""

    spans: tuple                  # spans crossed by the record, m (``identify.crossed_spans``)
    n_modes: int                  # frequencies identified per record
    settings: idf.Settings        # identification settings (f_max at most the Nyquist 0.5/dt)
    source: str                   # "vehicle" (body acceleration) or "contact" (contact point)


@dataclasses.dataclass(frozen=True)
class Plan:
    """The static part of a batch (hashable; the compile-cache key with the input shapes)."""

    n_steps: int                  # samples per record (t = 0 included)
    batched: tuple[str, ...]      # ``Inputs`` fields with a leading sample axis
    dt: float | None = None       # sampling interval, s, shared and static (None: Inputs.dt)
    crossing: bool = True         # simulate (True) or identify the given Inputs.record (False)
    road: RoadDraw | None = None  # draw the road per sample (None: Inputs.road_*, or smooth)
    draw_force: bool = False      # draw a white body force per sample at Inputs.power_dbw
    draw_noise: bool = False      # add white noise to the record at Inputs.snr_db
    scaling: NoiseScaling = NoiseScaling.PER_SAMPLE   # the disturbance convention
    identify: Identify | None = None   # identify each record (Outputs.frequencies)
    histories: tuple[str, ...] = ()    # histories returned (``HISTORIES``)

    def __post_init__(self):
        object.__setattr__(self, "batched", tuple(self.batched))
        object.__setattr__(self, "histories", tuple(self.histories))
        unknown = sorted(set(self.batched) - set(Inputs._fields))
        if unknown:
            raise ValueError(f"Plan.batched names {unknown}; allowed: {', '.join(Inputs._fields)}")
        if not self.batched:
            raise ValueError("Plan.batched is empty; allowed: one or more Inputs fields")
        bad = sorted(set(self.histories) - set(HISTORIES))
        if bad:
            raise ValueError(f"Plan.histories names {bad}; allowed: {', '.join(HISTORIES)}")
        if self.identify is not None and self.dt is None:
            raise ValueError("Plan.identify needs a static Plan.dt (identify_core's dt is static)")
        if not self.crossing and (self.identify is None or self.histories):
            raise ValueError("Plan.crossing = False identifies given records: it needs "
                             "Plan.identify and returns no histories")


class Inputs(NamedTuple):
    """Inputs of a batch: each field batched (leading sample axis, ``Plan.batched``), shared
    by every sample, or None (not used). Shapes are those of one sample."""

    key: jax.Array | None = None          # (2,) uint32 raw PRNG key: road, force, noise
    model: ContactModel | None = None     # contact model of the bridge
    vehicle: Vehicle | None = None        # the vehicle (its speed sets the contact path)
    dt: jax.Array | None = None           # () sampling interval, s (when Plan.dt is None)
    grade: jax.Array | None = None        # () G_d(n0) of the drawn road, m^3 (Plan.road)
    road_x0: jax.Array | None = None      # () first grid point of a given road, m
    road_dx: jax.Array | None = None      # () grid spacing of a given road, m
    road_r: jax.Array | None = None       # (n_points,) given road height on that grid, m
    road_slope: jax.Array | None = None   # (n_points,) its slope dr/dx, m/m
    force: jax.Array | None = None        # (n_steps,) given body force, N
    power_dbw: jax.Array | None = None    # () power of the drawn force, dBW (Plan.scaling)
    snr_db: jax.Array | None = None       # () SNR of the record's noise, dB (Plan.scaling)
    probes: jax.Array | None = None       # (n_probes,) bridge positions recorded, m
    record: jax.Array | None = None       # (n_steps,) record to identify (Plan.crossing False)
    finite: jax.Array | None = None       # () bool, that record's crossing stayed finite


class Outputs(NamedTuple):
    """Outputs of a batch (leading sample axis); None where the plan does not produce them."""

    finite: jax.Array                     # (n,) bool: False where the crossing blew up
    frequencies: jax.Array | None = None  # (n, n_modes) identified, Hz, NaN: not found
    vehicle_acc: jax.Array | None = None  # (n, n_steps) body acceleration (noise added), m/s^2
    vehicle_vel: jax.Array | None = None  # (n, n_steps) body velocity, m/s
    vehicle_disp: jax.Array | None = None  # (n, n_steps) body displacement, m
    bridge_disp: jax.Array | None = None  # (n, n_steps) deflection at the first probe, m
    bridge_vel: jax.Array | None = None   # (n, n_steps) its velocity, m/s
    bridge_acc: jax.Array | None = None   # (n, n_steps) its acceleration, m/s^2


def split_key(key):
    """(road, force, noise) keys of a sample's key (``jax.random.split(key, 3)``)."""
    k_road, k_force, k_noise = jax.random.split(key, 3)
    return k_road, k_force, k_noise


def sample_keys(seed: int, start: int, stop: int) -> np.ndarray:
    """Raw PRNG keys of samples start..stop-1: fold_in(PRNGKey(seed), i), (n, key size) uint32."""
    base = jax.random.PRNGKey(int(seed))
    idx = jnp.arange(start, stop, dtype=jnp.uint32)
    return np.asarray(jax.vmap(lambda i: jax.random.fold_in(base, i))(idx))


def _profile(plan: Plan, x: Inputs, k_road):
    if plan.road is not None:
        return plan.road.profile(k_road, x.grade)
    if x.road_r is None:
        return None
    grid = x.road_x0 + jnp.arange(x.road_r.shape[-1], dtype=jnp.float64) * x.road_dx
    return Profile(x=grid, r=x.road_r, slope=x.road_slope)


def _identified(plan: Plan, record, vehicle, finite):
    spec = plan.identify
    ident = idf.identify_core(record, vehicle.speed, vehicle.mass, vehicle.stiffness,
                              vehicle.damping, dt=plan.dt, spans=spec.spans,
                              n_modes=spec.n_modes, settings=spec.settings, source=spec.source)
    return jnp.where(finite, ident.frequencies, jnp.nan)


def sample(plan: Plan, x: Inputs) -> Outputs:
    """One sample (pure; ``executable`` vmaps it): steps 1-6 of the module docstring."""
    if not plan.crossing:
        return Outputs(finite=x.finite, frequencies=_identified(plan, x.record, x.vehicle, x.finite))
    k_road = k_force = k_noise = None
    if x.key is not None:
        k_road, k_force, k_noise = split_key(x.key)
    dt = plan.dt if plan.dt is not None else x.dt
    profile = _profile(plan, x, k_road)
    force = x.force
    if plan.draw_force:
        force = interference_force(k_force, plan.scaling.power_dbw_traced(x.power_dbw, dt),
                                   plan.n_steps)
    res = crossing(x.model, x.vehicle, dt, n_steps=plan.n_steps, profile=profile,
                   interference_force=force, probes=() if x.probes is None else x.probes)
    acc = res.vehicle_acc
    if plan.draw_noise:
        acc = add_signal_noise(k_noise, acc, plan.scaling.snr_db_traced(x.snr_db, dt))
    freqs = None if plan.identify is None else _identified(plan, acc, x.vehicle, res.finite)
    hist = {name: (acc if name == "vehicle_acc" else getattr(res, name))
            for name in plan.histories}
    for name in ("bridge_disp", "bridge_vel", "bridge_acc"):
        if name in hist:
            hist[name] = hist[name][:, 0]
    return Outputs(finite=res.finite, frequencies=freqs, **hist)


def _local(plan: Plan):
    axes = Inputs(*(0 if f in plan.batched else None for f in Inputs._fields))
    return jax.vmap(functools.partial(sample, plan), in_axes=(axes,))


def _build(plan: Plan, mesh: Mesh):
    specs = Inputs(*(PartitionSpec(AXIS) if f in plan.batched else PartitionSpec()
                     for f in Inputs._fields))
    # check_vma=False: the kernels build their scan carries from constants (device-invariant)
    # that become sample-varying; nothing here communicates across devices
    return jax.jit(jax.shard_map(_local(plan), mesh=mesh, in_specs=(specs,),
                                 out_specs=PartitionSpec(AXIS), check_vma=False))


def make_mesh(devices=None) -> Mesh:
    """One-axis (``AXIS``) mesh of ``devices`` (default ``jax.devices()``: every device of
    every process)."""
    devs = list(jax.devices() if devices is None else devices)
    if not devs:
        raise ValueError("devices is empty; allowed: one or more JAX devices")
    return Mesh(np.array(devs), (AXIS,))


def place(plan: Plan, mesh: Mesh, inputs: Inputs) -> Inputs:
    """Global arrays of host inputs: batched fields sharded over ``AXIS``, the others
    replicated; leaves already placed with that sharding are kept as they are."""
    shard, rep = NamedSharding(mesh, PartitionSpec(AXIS)), NamedSharding(mesh, PartitionSpec())

    def put(a, sharding):
        if isinstance(a, jax.Array) and a.sharding == sharding:
            return a
        x = np.asarray(a)
        return jax.make_array_from_callback(x.shape, sharding, lambda idx: x[idx])

    return Inputs(*(None if v is None else jax.tree_util.tree_map(
        functools.partial(put, sharding=shard if f in plan.batched else rep), v)
        for f, v in zip(Inputs._fields, inputs)))


def executable(plan: Plan, mesh: Mesh, inputs: Inputs):
    """The AOT-compiled batch function of ``plan`` on ``mesh`` for inputs of this structure
    and these shapes (placed arrays or ``jax.ShapeDtypeStruct`` with shardings), cached
    (``cache.executable_for``): call it as ``fn(placed_inputs) -> Outputs``. Values of the
    inputs (grade, levels, every bridge and vehicle number) are traced: changing them reuses
    the executable."""
    leaves, tree = jax.tree_util.tree_flatten(inputs)
    shapes = tuple((tuple(a.shape), str(a.dtype)) for a in leaves)
    key = (plan, tuple(d.id for d in mesh.devices.flat), tree, shapes)
    return executable_for(key, lambda: _build(plan, mesh).lower(inputs).compile())


def to_host(tree):
    """NumPy copies of a tree of global arrays (all-gathered over processes); None kept."""
    if jax.process_count() > 1:
        from jax.experimental import multihost_utils

        return jax.tree_util.tree_map(
            lambda x: np.asarray(multihost_utils.process_allgather(x, tiled=True)), tree)
    return jax.tree_util.tree_map(np.asarray, tree)


def check_size(plan: Plan, inputs: Inputs) -> sizing.Estimate:
    """The memory estimate of a batch (``sizing.estimate``: its samples' crossings, drawn roads
    and spectra); raises ``sizing.MemoryBudgetError`` (a ValueError) over the budget."""
    lead = [jax.tree_util.tree_leaves(getattr(inputs, f)) for f in plan.batched]
    n = next((int(np.shape(v[0])[0]) for v in lead if v), 1)
    road = plan.road
    pts = 0 if road is None else profile_grid(road.length, road.dx, road.band[1])[0]
    m = int(np.shape(inputs.model.omega2)[-1]) if inputs.model is not None and plan.crossing else 0
    spec = plan.identify
    est = sizing.estimate(n_steps=plan.n_steps if plan.crossing else 0, n_modes=m,
                          n_probes=0 if inputs.probes is None else int(np.shape(inputs.probes)[-1]),
                          batch=n, profile_points=pts, n_harmonics=0 if road is None else road.n_harmonics,
                          road_method="fft" if road is None else road.method,
                          spectrum_points=0 if spec is None else idf.fft_length(plan.n_steps, spec.settings.pad,
                                                                                spec.settings.n_fft))
    return sizing.require(est, f"a batch of {n} samples", hint=f"{plan.n_steps} steps each: "
                          "fewer samples at once (a smaller batch) or a shorter record lowers it")


def run(plan: Plan, mesh: Mesh, inputs: Inputs) -> Outputs:
    """Size the batch (``check_size``), place ``inputs``, run the (cached) executable, return
    NumPy ``Outputs``."""
    check_size(plan, inputs)
    placed = place(plan, mesh, inputs)
    return to_host(executable(plan, mesh, placed)(placed))
