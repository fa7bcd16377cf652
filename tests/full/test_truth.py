"""The built apparatus comes from the truth seed alone: the same truth with fresh noise on a
restart or resume, another truth for another seed, nothing drawn by the model engine."""

from __future__ import annotations

import json

import numpy as np

from gctl.config.loader import load_apparatus
from sim_backend.config import load_simulator_config
from sim_backend.instrument import Instrument, drawn_truth
from sim_backend.state import State

CFG = load_apparatus("config2")
SIM = load_simulator_config(None, ["engine=full", "full.n_atoms=20", "full.n_atoms_jacobian=4"])


def _phases(noise_seed: int, truth_seed: int | None) -> np.ndarray:
    physics = Instrument(CFG, SIM, noise_seed, truth_seed=truth_seed).physics
    return physics.entry(State(1, "close", 0.0, CFG.coils))[0]  # type: ignore[union-attr]


def test_same_truth_seed_same_apparatus_whatever_the_noise() -> None:
    drawn = drawn_truth(CFG, SIM, 5)
    assert drawn is not None and drawn == drawn_truth(CFG, SIM, 5)
    assert drawn != drawn_truth(CFG, SIM, 6)
    json.dumps(drawn)  # goes into the sealed record as it is
    assert len(drawn["source_mass"]["position_m"]) == 12  # type: ignore[index]
    assert drawn_truth(CFG, load_simulator_config(None, []), 5) is None  # model engine
    assert drawn_truth(CFG, SIM, None) is None  # no seed: the nominal apparatus
    # the table's atoms come from the noise seed: compare the drawn apparatus's effect on the
    # same atoms (noise seed 0) with another truth seed, and the same truth on other atoms
    same = _phases(0, 5)
    assert np.array_equal(same, _phases(0, 5))
    assert not np.array_equal(same, _phases(0, 6))
    assert not np.array_equal(same, _phases(1, 5))
