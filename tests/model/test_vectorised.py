"""The plant's step in vector lanes (soarbench.model.vectorised) against the scalar native step.

Exact lanes (the transcendentals through the scalar libm; ``Plant.batch_step``'s default): the native
step's very bits. Fast lanes (libmvec): equal within 1e-12 relative per element and sub-step, where
"relative" is to max(|scalar value|, 1e-2) in the state's own unit (m, m/s, rad, rad/s): values below
1 cm, 1 cm/s or 10 mrad are held to 1e-14 absolute instead (their ulp-level differences come from larger
terms they are sums of). A full hold of ``substeps`` sub-steps is held to ``substeps`` times that. Exact
operations are exact (the same bits); the fast lanes' differences come from libmvec's vector
transcendentals (within 4 ulp) against libm's (within 1 ulp).
"""

from __future__ import annotations

import numpy as np
import pytest

from soarbench.atmosphere import Air, BellThermal, DrydenTurbulence
from soarbench.model import vectorised
from soarbench.model.compiled import compile_function
from soarbench.model.plant import initial_state, make_plant

PER_SUBSTEP = 1e-12
FLOOR = 1e-2
AIRS = {
    "bell": Air((BellThermal(),)),
    "dryden": Air((DrydenTurbulence(intensity="moderate"),)),
    "calm": Air(),
}
FIDELITIES = ("pointmass", "sixdof")

available = vectorised.detect_target() is not None and vectorised.vector_step(make_plant("pointmass")) is not None
needs_vector = pytest.mark.skipif(not available, reason="no vector step here (not x86-64 Linux, no gcc or libmvec)")


def relative_error(got: np.ndarray, expected: np.ndarray) -> float:
    return float(np.max(np.abs(got - expected) / np.maximum(np.abs(expected), FLOOR)))


def near_trim(plant, air: Air, n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``n`` states scattered about the start state (positions over the thermal, attitudes and rates off
    trim), commands inside the box, the air's numbers per glider."""
    rng = np.random.default_rng(seed)
    states = np.tile(initial_state(plant, air, -50.0, -50.0, 100.0, 8.0)[:, None], (1, n))
    states[0:2] += rng.uniform(-100.0, 100.0, (2, n))
    states[2] = rng.uniform(30.0, 300.0, n)
    states[3:] += 0.1 * rng.standard_normal((plant.n_state - 3, n))
    commands = np.vstack([rng.uniform(-0.17, 0.17, n), rng.uniform(-0.78, 0.78, n)])
    air_params = np.tile(air.parameter_vector()[:, None], (1, n))
    return states, commands, air_params


def scalar_columns(function, states, commands, air_params) -> np.ndarray:
    return np.column_stack([np.asarray(function(states[:, j], commands[:, j], air_params[:, j])).ravel()
                            for j in range(states.shape[1])])


def same_bits(got: np.ndarray, expected: np.ndarray) -> bool:
    """Equal bit for bit where finite, non-finite at the same places (a NaN's payload is not compared)."""
    finite = np.isfinite(expected)
    return bool(np.array_equal(np.isfinite(got), finite)
                and got[finite].tobytes() == expected[finite].tobytes()
                and np.array_equal(np.isnan(got), np.isnan(expected)))


@needs_vector
@pytest.mark.parametrize("air_name", list(AIRS))
@pytest.mark.parametrize("fidelity", FIDELITIES)
def test_exact_lanes_are_the_native_steps_bits(fidelity, air_name):
    air = AIRS[air_name]
    plant = make_plant(fidelity, air)
    n = 29  # not a multiple of any block
    states, commands, air_params = near_trim(plant, air, n, seed=7)
    states[:, 5] = np.nan  # a glider gone non-finite stays so, and alone
    expected = scalar_columns(plant.native_step, states, commands, air_params)
    for threads in (1, 2):
        got = np.asarray(vectorised.batch_step(plant, n, threads=threads, exact=True)(states, commands, air_params))
        assert same_bits(got, expected)
    for width in (1, 17):  # a last single glider flies the scalar step: the same bits
        got = np.asarray(vectorised.batch_step(plant, width, exact=True)(states[:, :width], commands[:, :width],
                                                                         air_params[:, :width]))
        assert same_bits(got, expected[:, :width])
    # chained: a 60 s flight of the batch is the native step's flight
    batch = vectorised.batch_step(plant, n, exact=True)
    flown, reference = states, states
    for _ in range(60):
        flown = np.asarray(batch(flown, commands, air_params))
        reference = scalar_columns(plant.native_step, reference, commands, air_params)
    assert same_bits(flown, reference)


@needs_vector
@pytest.mark.parametrize("fidelity", FIDELITIES)
def test_plant_batch_step_is_exact_by_default_and_fast_on_request(fidelity):
    air = AIRS["dryden"]
    plant = make_plant(fidelity, air)
    n = 13
    states, commands, air_params = near_trim(plant, air, n, seed=8)
    expected = scalar_columns(plant.native_step, states, commands, air_params)
    assert "_exact_" in plant.batch_step(n).name()
    assert same_bits(np.asarray(plant.batch_step(n)(states, commands, air_params)), expected)
    fast = plant.batch_step(n, fast=True)
    assert fast.name().startswith("vector_") and "_exact" not in fast.name()
    assert relative_error(np.asarray(fast(states, commands, air_params)), expected) <= plant.substeps * PER_SUBSTEP


@needs_vector
@pytest.mark.parametrize("air_name", list(AIRS))
@pytest.mark.parametrize("fidelity", FIDELITIES)
def test_one_substep_equals_the_scalar_substep(fidelity, air_name):
    air = AIRS[air_name]
    plant = make_plant(fidelity, air)
    vector = vectorised.compile_vector(plant.substep, 1)
    scalar = compile_function(plant.substep)
    states, commands, air_params = near_trim(plant, air, 203, seed=1)
    got = np.asarray(vector.mapped(203)(states, commands, air_params))
    expected = np.asarray(scalar.map(203)(states, commands, air_params))
    assert np.isfinite(expected).all()
    assert relative_error(got, expected) <= PER_SUBSTEP
    # the exact operations are exact: most elements are the scalar's very bits
    assert np.mean(got == expected) > 0.3


@needs_vector
@pytest.mark.parametrize("air_name", ["bell", "dryden"])
@pytest.mark.parametrize("fidelity", FIDELITIES)
def test_one_hold_equals_the_native_step(fidelity, air_name):
    air = AIRS[air_name]
    plant = make_plant(fidelity, air)
    states, commands, air_params = near_trim(plant, air, 37, seed=2)
    got = np.asarray(vectorised.batch_step(plant, 37, threads=1)(states, commands, air_params))
    expected = scalar_columns(plant.native_step, states, commands, air_params)
    assert relative_error(got, expected) <= plant.substeps * PER_SUBSTEP


@needs_vector
@pytest.mark.parametrize("air_name", ["bell", "dryden"])
@pytest.mark.parametrize("fidelity", FIDELITIES)
def test_a_hundred_chained_holds(fidelity, air_name):
    """Along the scalar plant's 100-hold flights, each vector hold from the scalar's state is within the
    hold's bound; in the bell thermal the vector plant's own chained flights stay within 1e-10 of the
    scalar's (in turbulence the chained flights part faster: differences of an ulp grow with the gusts)."""
    air = AIRS[air_name]
    plant = make_plant(fidelity, air)
    n = 12
    rng = np.random.default_rng(3)
    states = np.tile(initial_state(plant, air, -50.0, -50.0, 100.0, 8.0)[:, None], (1, n))
    states[0:2] += rng.uniform(-60.0, 60.0, (2, n))
    commands = np.vstack([rng.uniform(-0.05, 0.05, n), rng.uniform(-0.6, 0.6, n)])
    air_params = np.tile(air.parameter_vector()[:, None], (1, n))
    vector, scalar = vectorised.batch_step(plant, n, threads=1), plant.batch_step(n)
    chained, reference = states, states
    for _ in range(100):
        one = np.asarray(vector(reference, commands, air_params))
        chained = np.asarray(vector(chained, commands, air_params))
        reference = np.asarray(scalar(reference, commands, air_params))
        assert relative_error(one, reference) <= plant.substeps * PER_SUBSTEP
    assert np.isfinite(reference).all()
    if air_name == "bell":
        assert relative_error(chained, reference) <= 1e-10


@needs_vector
def test_batches_of_any_size_and_gliders_independent_of_their_batch():
    air = AIRS["bell"]
    plant = make_plant("pointmass", air)
    lanes = vectorised.vector_step(plant).lanes
    n = 2 * lanes + 3  # not a multiple of the block
    states, commands, air_params = near_trim(plant, air, n, seed=4)
    together = np.asarray(vectorised.batch_step(plant, n, threads=1)(states, commands, air_params))
    alone = np.column_stack([np.asarray(vectorised.batch_step(plant, 1)(states[:, j], commands[:, j],
                                                                         air_params[:, j])).ravel()
                             for j in range(n)])
    assert together.tobytes() == alone.tobytes()
    order = np.random.default_rng(5).permutation(n)
    shuffled = np.asarray(vectorised.batch_step(plant, n, threads=1)(states[:, order], commands[:, order],
                                                                      air_params[:, order]))
    assert shuffled.tobytes() == together[:, order].tobytes()
    threaded = np.asarray(vectorised.batch_step(plant, n, threads=2)(states, commands, air_params))
    assert threaded.tobytes() == together.tobytes()
    # a glider gone non-finite leaves its neighbours' numbers alone
    broken = states.copy()
    broken[:, 1] = np.nan
    broken[3, 2] = np.inf
    flown = np.asarray(vectorised.batch_step(plant, n, threads=1)(broken, commands, air_params))
    assert not np.isfinite(flown[:, 1]).any()
    assert flown[:, 3:].tobytes() == together[:, 3:].tobytes() and flown[:, 0].tobytes() == together[:, 0].tobytes()


@needs_vector
@pytest.mark.parametrize("name", [name for name in vectorised.PREFERENCE if vectorised.detect_target(name)])
def test_every_instruction_set_this_cpu_runs(name):
    air = AIRS["bell"]
    for fidelity in FIDELITIES:
        plant = make_plant(fidelity, air)
        states, commands, air_params = near_trim(plant, air, 11, seed=6)
        expected = scalar_columns(plant.native_step, states, commands, air_params)
        for exact in (False, True):
            vector = vectorised.vector_step(plant, name, exact)
            assert vector is not None and vector.lanes == vectorised.TARGETS[name].lanes
            got = np.asarray(vector.mapped(11)(states, commands, air_params))
            if exact:
                assert same_bits(got, expected)
            else:
                assert relative_error(got, expected) <= plant.substeps * PER_SUBSTEP


def test_switched_off_or_unsupported_gives_none(monkeypatch):
    plant = make_plant("pointmass")
    monkeypatch.setenv(vectorised.DISABLE_VARIABLE, "0")
    assert vectorised.batch_step(plant, 8) is None
    monkeypatch.delenv(vectorised.DISABLE_VARIABLE)
    monkeypatch.setattr(vectorised, "cpu_flags", lambda: frozenset())
    assert vectorised.detect_target() is None and vectorised.batch_step(plant, 8) is None


def test_operations_without_a_vector_form_are_refused():
    import casadi as ca
    x = ca.SX.sym("x", 2)
    u, p = ca.SX.sym("u", 2), ca.SX.sym("p", 1)
    function = ca.Function("f", [x, u, p], [ca.vertcat(ca.floor(x[0]), x[1])])
    with pytest.raises(vectorised.Unsupported):
        vectorised.source(function, 1, "f", vectorised.TARGETS["sse2"])


def test_constants_are_written_exactly():
    for value in (0.1, -1.0 / 3.0, 5e-324, 1.7976931348623157e308):
        assert float.fromhex(vectorised._literal(value)) == value


@needs_vector
@pytest.mark.parametrize("fast", [False, True], ids=["exact", "fast"])
@pytest.mark.parametrize("fidelity", FIDELITIES)
def test_the_buffered_call_is_the_functions_bits(fidelity, fast):
    """``Plant.batch_step(n, fast, buffered=True)`` on numpy arrays: the Function's numbers bit for bit, at
    sizes that are no multiple of the lanes (a narrower last block; one glider left over)."""
    lanes = vectorised.vector_step(make_plant(fidelity, AIRS["bell"])).lanes
    for air_name in ("bell", "calm"):
        air = AIRS[air_name]
        plant = make_plant(fidelity, air)
        for n in (2 * lanes + 3, lanes + 1, 1):
            states, commands, air_params = near_trim(plant, air, n, seed=9)
            if n > 2:
                states[:, 2] = np.nan  # a non-finite glider: the same NaNs in the same places
            function, step = plant.batch_step(n, fast), plant.batch_step(n, fast, buffered=True)
            assert isinstance(step, vectorised.Buffered) and step.function is function
            expected = np.asarray(function(states, commands, air_params))
            got = step(states, commands, air_params)
            assert isinstance(got, np.ndarray) and got.shape == (plant.n_state, n) and got.dtype == np.float64
            assert same_bits(got, expected)
            # chained over 5 holds, fed back its own results (and the Function its own DMs)
            flown, reference = got, function(states, commands, air_params)
            for _ in range(5):
                flown = step(flown, commands, air_params)
                reference = function(reference, commands, air_params)
            assert same_bits(flown, np.asarray(reference))
    assert plant.batch_step(n, fast, buffered=True) is step  # one per Function


@needs_vector
def test_the_buffered_call_takes_what_the_function_takes_and_keeps_no_result():
    air = AIRS["bell"]
    plant = make_plant("sixdof", air)
    n = 11
    states, commands, air_params = near_trim(plant, air, n, seed=10)
    function, step = plant.batch_step(n, True), plant.batch_step(n, True, buffered=True)
    expected = np.asarray(function(states, commands, air_params))
    kept = states.copy()
    first = step(states, commands, air_params)
    assert np.array_equal(states, kept)  # the arguments are read, not written
    # one air column for every glider, as CasADi's call repeats it; a Fortran-ordered, a strided argument
    assert same_bits(step(np.asfortranarray(states), commands, air.parameter_vector()), expected)
    wide = np.zeros((plant.n_state, 2 * n))
    wide[:, ::2] = states
    assert same_bits(step(wide[:, ::2], commands, air_params[:, :1]), expected)
    assert same_bits(first, expected)  # a later call does not write into an earlier result
    # one glider: its 1-D state, as the Function takes it
    one = plant.batch_step(1, True, buffered=True)
    assert same_bits(one(states[:, 0], commands[:, 0], air_params[:, 0])[:, 0],
                     np.asarray(plant.batch_step(1, True)(states[:, 0], commands[:, 0], air_params[:, 0])).ravel())
    with pytest.raises(ValueError, match="argument 0 has shape"):
        step(states[:, :3], commands, air_params)
    with pytest.raises(TypeError):
        step(states, commands)


def test_the_buffered_call_of_the_scalar_batch(monkeypatch):
    """Without vector lanes (switched off here) the buffered call wraps the scalar batch: its bits too."""
    monkeypatch.setenv(vectorised.DISABLE_VARIABLE, "0")
    air = AIRS["dryden"]
    plant = make_plant("pointmass", air)
    n = 7
    states, commands, air_params = near_trim(plant, air, n, seed=11)
    function = plant.batch_step(n, fast=True)
    assert not function.name().startswith("vector_")
    step = plant.batch_step(n, fast=True, buffered=True)
    assert step.function is function
    assert same_bits(step(states, commands, air_params), np.asarray(function(states, commands, air_params)))
    assert same_bits(step(states, commands, air_params), scalar_columns(plant.native_step, states, commands,
                                                                       air_params))
