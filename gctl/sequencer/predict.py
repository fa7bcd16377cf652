"""What the sequencer needs from the apparatus model (analysis.model, never the simulator):
predicted Delta nu_0, and cloud-averaged gradiometer phases for the nominal apparatus.

Gradiometer phases are upper-cloud mean minus lower-cloud mean over fixed seeded samples of
``n_atoms`` atoms per cloud (the same atoms for every term: common random numbers). One model
per k_sign, as in the simulator: the recoil direction changes the trajectories.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from analysis.model.apparatus import ApparatusModel
from analysis.model.trajectories import Atoms
from gctl.config.schema import ApparatusConfig
from gctl.protocol.apparatus import with_coil_settings
from gctl.protocol.messages import CoilSettings


class Predictions:
    """Model predictions for one apparatus config (the analysis side's belief)."""

    def __init__(self, cfg: ApparatusConfig, n_atoms: int, seed: int) -> None:
        self.cfg = cfg
        self.n_atoms = n_atoms
        self._seed = seed
        self._base = ApparatusModel(cfg)
        self._atoms: dict[int, tuple[Atoms, Atoms]] = {}
        self._cache: dict[tuple[object, ...], float] = {}

    def model(self, k_sign: int) -> ApparatusModel:
        m = self._base.for_k_sign(k_sign)
        if k_sign not in self._atoms:
            rng = np.random.default_rng(self._seed)
            self._atoms[k_sign] = (
                m.sample_atoms("upper", rng, self.n_atoms),
                m.sample_atoms("lower", rng, self.n_atoms),
            )
        return m

    def _gradiometer(
        self, key: tuple[object, ...], k_sign: int, term: Callable[[ApparatusModel, Atoms], object]
    ) -> float:
        if key not in self._cache:
            m = self.model(k_sign)
            up, dw = self._atoms[k_sign]
            self._cache[key] = float(np.mean(term(m, up)) - np.mean(term(m, dw)))  # type: ignore[arg-type]
        return self._cache[key]

    def delta_nu0_hz(self, position: str, k_sign: int = 1) -> float:
        """Single-particle Delta nu_0 (nominal cloud centres), the scan's centre."""
        return self.model(k_sign).delta_nu0_hz(position)  # type: ignore[arg-type]

    def gravity_rad(self, position: str, k_sign: int) -> float:
        """Source mass at ``position`` plus the Earth's gradient."""
        return self._gradiometer(
            ("gravity", position, k_sign),
            k_sign,
            lambda m, a: m.gravity_phase_rad(a, position),  # type: ignore[arg-type]
        )

    def compensation_rad(self, detuning_hz: float, k_sign: int) -> float:
        return self._gradiometer(
            ("compensation", detuning_hz, k_sign),
            k_sign,
            lambda m, a: m.compensation_phase_rad(a, detuning_hz),
        )

    def phi_b_rad(self, coils: CoilSettings, k_sign: int) -> float:
        """Phi_B of the coil settings (geometry from the config)."""
        full = with_coil_settings(self.cfg.coils, coils)
        return self._gradiometer(
            ("magnetic", coils, k_sign), k_sign, lambda m, a: m.magnetic_phase_rad(a, full)
        )
