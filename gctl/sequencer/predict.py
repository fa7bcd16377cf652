"""What the sequencer needs from the apparatus model (analysis.model, never the simulator):
predicted Delta nu_0, and the cloud-averaged gradiometer Phi_B of the Delta nu_0 scan.

Phi_B is the upper-cloud mean minus the lower-cloud mean over fixed seeded samples of ``n_atoms``
atoms per cloud (the same atoms for every coil setting: common random numbers). One model per
k_sign, as in the simulator: the recoil direction changes the trajectories.
"""

from __future__ import annotations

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
        self._phi_b: dict[tuple[CoilSettings, int], float] = {}

    def model(self, k_sign: int) -> ApparatusModel:
        m = self._base.for_k_sign(k_sign)
        if k_sign not in self._atoms:
            rng = np.random.default_rng(self._seed)
            self._atoms[k_sign] = (
                m.sample_atoms("upper", rng, self.n_atoms),
                m.sample_atoms("lower", rng, self.n_atoms),
            )
        return m

    def delta_nu0_hz(self, position: str, k_sign: int = 1) -> float:
        """Single-particle Delta nu_0 (nominal cloud centres), the scan's centre."""
        return self.model(k_sign).delta_nu0_hz(position)  # type: ignore[arg-type]

    def phi_b_rad(self, coils: CoilSettings, k_sign: int) -> float:
        """Phi_B of the coil settings (geometry from the config), upper minus lower cloud mean."""
        key = (coils, k_sign)
        if key not in self._phi_b:
            m = self.model(k_sign)
            full = with_coil_settings(self.cfg.coils, coils)
            up, dw = (m.magnetic_phase_rad(a, full) for a in self._atoms[k_sign])
            self._phi_b[key] = float(np.mean(up) - np.mean(dw))
        return self._phi_b[key]
