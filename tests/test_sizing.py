"""Runs are sized before they start and refused over the memory budget (vcb_jax.sizing).

References: the buffers XLA assigns to the compiled programs (``Compiled.memory_analysis``:
temporaries plus outputs), which are the arrays a run allocates; and the cases of issue 14
(speed 1e-6 m/s, elements_per_span 100000, n_harmonics 1e8), each of which planned tens to
thousands of GB. Scenario: yang2004, the smallest preset.
"""

import math

import jax
import jax.numpy as jnp
import pytest

import vcb_jax as vcb
from vcb_jax import presets, sizing
from vcb_jax.cli import main
from vcb_jax.crossing import simulate as S
from vcb_jax.fe.assembly import mesh
from vcb_jax.roads import roughness as R

SC = presets.get("yang2004")


def _buffers(compiled) -> int:
    ma = compiled.memory_analysis()
    return ma.temp_size_in_bytes + ma.output_size_in_bytes


@pytest.mark.parametrize("n_probes", [1, 3])
def test_crossing_estimate_matches_the_compiled_buffers(n_probes):
    """Within a factor 1.5 either way: the estimate is a per-step and per-probe count of the
    arrays the kernel allocates, so it must track XLA's buffer assignment, not just bound it."""
    n_free = mesh(SC.bridge).n_free
    cm = S.contact_model(SC.bridge, None, True)
    n = 20000
    c = S._crossing_jit.lower(cm, SC.vehicle, SC.dt, n_steps=n, profile=None, interference_force=None,
                              probes=jnp.linspace(1.0, 20.0, n_probes), integrator="wilson", theta=1.4,
                              block=None, adjoint=True).compile()
    est = sizing.estimate(n_steps=n, n_modes=n_free, n_dof=n_free, n_probes=n_probes)
    ratio = dict(est.parts)["crossing"] / _buffers(c)
    assert 1 / 1.5 < ratio < 1.5, ratio


@pytest.mark.parametrize("method, n_points, n_harmonics", [("harmonic", 521, 3000), ("harmonic", 2001, 20000),
                                                           ("fft", 5001, 0)])
def test_road_estimate_matches_the_compiled_buffers(method, n_points, n_harmonics):
    """Within a factor 2 either way (the fft comb's length is a power of two, which the
    estimate rounds to as the synthesis does)."""
    key = jax.random.PRNGKey(0)
    if method == "harmonic":
        block = max(8, int(math.ceil(math.sqrt(n_points) / 8.0)) * 8)
        c = R._synthesise.lower(key, 1e-6, 0.01, 5.0, 0.0, 0.05, n_points=n_points, block=block,
                                n_harmonics=n_harmonics, jitter=True).compile()
    else:
        c = R._synthesise_fft.lower(key, jnp.float64(1e-6), 0.0, n_points=n_points, dx=0.05,
                                    n_min=0.01, n_max=5.0).compile()
    est = sizing.estimate(profile_points=n_points, n_harmonics=n_harmonics, road_method=method).total
    assert 0.5 < est / _buffers(c) < 2.0, est / _buffers(c)


def test_the_issue_cases_are_refused_before_any_work(monkeypatch):
    monkeypatch.setenv(sizing.ENV, "16")  # the default on a 32 GB machine; each case plans > 100 GB
    slow = vcb.Vehicle(mass=1200.0, stiffness=500e3, damping=0.0, speed=1e-6)
    with pytest.raises(sizing.MemoryBudgetError, match=r"needs about .* GB.*over the memory budget .* GB"):
        vcb.simulate(SC.bridge, slow, SC.dt)
    with pytest.raises(ValueError, match=r"modal analysis needs about .*elements_per_span = 100000"):
        vcb.natural_frequencies(SC.bridge.replace(elements_per_span=100000))
    with pytest.raises(ValueError, match=r"road profile needs about 1\d\d GB"):  # ~147 GB
        R.iso8608(jax.random.PRNGKey(0), "A", 26.0, n_harmonics=int(1e8), method="harmonic")


def test_the_budget_is_settable_and_checked(monkeypatch):
    monkeypatch.delenv(sizing.ENV, raising=False)
    default, source = sizing.memory_budget()
    assert default == int(sizing.DEFAULT_FRACTION * sizing.physical_memory()) and "this machine" in source
    monkeypatch.setenv(sizing.ENV, "2.5")
    assert sizing.memory_budget() == (int(2.5e9), sizing.ENV)
    sizing.set_memory_budget(0.0001)
    try:
        assert sizing.memory_budget()[0] == int(1e5)
        with pytest.raises(sizing.MemoryBudgetError, match="--memory-budget"):
            vcb.simulate(SC.bridge, SC.vehicle, SC.dt)  # 2 501 steps, about 0.6 MB
    finally:
        sizing.set_memory_budget(None)
    for bad in (0, -1.0, math.inf, True):
        with pytest.raises(ValueError, match="memory budget"):
            sizing.set_memory_budget(bad)


@pytest.mark.parametrize("argv", [
    ["identify", "--preset", "yang2004", "--speed", "1e-3", "--memory-budget", "1"],   # 25 M steps
    ["montecarlo", "--preset", "yang2004", "--samples", "2", "--roughness-method", "harmonic",
     "--n-harmonics", "100000000", "--no-progress", "--memory-budget", "16"],         # ~147 GB
    ["montecarlo", "--preset", "yang2004", "--samples", "32", "--speed", "0.01", "--no-progress",
     "--memory-budget", "4"],                         # a chunk of 32 crossings of 2.5 M steps
])
def test_cli_refuses_an_oversized_run_in_one_line(argv, tmp_path, capsys, monkeypatch):
    monkeypatch.delenv(sizing.ENV, raising=False)
    assert main([*argv, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "needs about" in err[0] and "memory budget" in err[0], err
    assert not (tmp_path / "out").exists()  # nothing written, nothing computed


def test_cli_memory_budget_flag_is_checked(tmp_path, capsys):
    assert main(["identify", "--preset", "yang2004", "--memory-budget", "0", "--out", str(tmp_path)]) == 2
    assert "--memory-budget" in capsys.readouterr().err


def test_a_batch_is_sized_before_it_is_placed(monkeypatch):
    """The studies' and Monte-Carlo's engine: 8 crossings of 25 M steps (about 46 GB) are
    refused before any input is placed or compiled."""
    from vcb_jax import batch

    monkeypatch.setenv(sizing.ENV, "4")
    cm = S.contact_model(SC.bridge, 4, True)
    plan = batch.Plan(n_steps=25_000_000, batched=("key",), dt=SC.dt)
    inputs = batch.Inputs(key=batch.sample_keys(0, 0, 8), model=cm, vehicle=SC.vehicle)
    with pytest.raises(sizing.MemoryBudgetError, match="a batch of 8 samples needs about"):
        batch.run(plan, batch.make_mesh(), inputs)
    small = batch.check_size(batch.Plan(n_steps=2501, batched=("key",), dt=SC.dt), inputs)
    assert 0 < small.total < 1e8
