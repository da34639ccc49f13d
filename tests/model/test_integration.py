"""The fixed RK4 sub-step count is converged (docs/performance.md records the convergence study)."""

import numpy as np
import pytest

import soarbench.model.plant as plant_module
from soarbench.atmosphere import Air, BellThermal
from soarbench.model.airframe import DEFAULT_AIRFRAME
from soarbench.model.plant import SUBSTEPS, Fidelity, _build, default_settings, initial_state


def _fly(fidelity: Fidelity, substeps: int, commands: np.ndarray) -> np.ndarray:
    air = Air((BellThermal(w_max=4.0, radius=50.0),))
    saved = plant_module.SUBSTEPS[fidelity]
    plant_module.SUBSTEPS[fidelity] = substeps
    try:
        plant = _build(fidelity, DEFAULT_AIRFRAME, default_settings(fidelity), air)
    finally:
        plant_module.SUBSTEPS[fidelity] = saved
    state = initial_state(plant, air, -50.0, -50.0, 100.0, 8.0)
    p = air.parameter_vector()
    for command in commands:
        state = np.asarray(plant.step(state, command, p)).ravel()
    return np.append(state[:3], plant.read(state, p)["energy"])


@pytest.mark.parametrize("fidelity", list(Fidelity))
def test_substeps_converged(fidelity):
    rng = np.random.default_rng(0)
    commands = np.column_stack([rng.uniform(np.radians(-10), 0.0, 40), rng.uniform(-0.78, 0.78, 40)])
    chosen = _fly(fidelity, SUBSTEPS[fidelity], commands)
    reference = _fly(fidelity, 8 * SUBSTEPS[fidelity], commands)
    # 40 s of random commands: position within 0.2 m, energy within 0.05 J/kg (of ~1000)
    assert np.linalg.norm(chosen[:3] - reference[:3]) < 0.2
    assert abs(chosen[3] - reference[3]) < 0.05
