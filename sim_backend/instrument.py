"""The simulated instrument's devices: state, limits, and what a command or a shot does.

Holds the truth (apparatus config plus truth overrides the analysis never sees) and the
simulator config. Thread-safe: Zenoh calls the handlers from its own threads.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from gctl.config.schema import ApparatusConfig
from gctl.limits import RamanLimits, Range
from gctl.protocol.apparatus import coil_settings, raman_settings, with_coil_settings
from gctl.protocol.messages import (
    CoilSettings,
    RamanSettings,
    ShotResult,
    ShotTrigger,
    SourceMassSettings,
)
from gctl.protocol.server import DeviceStateError
from sim_backend.config import SimulatorConfig
from sim_backend.phases import PerShotPhysics, PhaseTable, Physics, State
from sim_backend.shots import ShotNoise


def _quantize(value: float, step: float) -> float:
    """``value`` on the grid of ``step`` (unchanged when it is already on it)."""
    if step <= 0:
        return value
    n = round(value / step)
    return value if abs(value / step - n) < 1e-6 else n * step


class Instrument:
    """Raman, source mass, coils and shot devices of one simulated rig."""

    def __init__(self, truth: ApparatusConfig, sim: SimulatorConfig, seed: int) -> None:
        self.truth = truth
        self.sim = sim
        seeds = np.random.SeedSequence(seed).spawn(2)
        self._rng = np.random.default_rng(seeds[0])
        self.noise = ShotNoise(sim, self._rng)
        physics = Physics(truth)
        self.physics = (
            PhaseTable(physics, sim.table, np.random.default_rng(seeds[1]))
            if sim.table.mode == "table"
            else PerShotPhysics(physics, sim.table)
        )
        i = truth.interferometer
        lim = sim.limits
        self.raman_limits = RamanLimits(
            detuning_hz=lim.detuning_hz, T_s=lim.T_s or Range(min=i.T_s, max=i.T_s)
        )
        self.mass_limits = lim.source_mass
        self.coil_limits = lim.coils
        self._lock = threading.Lock()
        self.raman = raman_settings(truth)
        self.mass = SourceMassSettings(position=sim.initial_position)
        self.mass_limits.check(self.mass)
        self.coils = coil_settings(truth.coils)
        self._coils_model = truth.coils
        self._t0_s = sim.clock.start_unix_s if sim.clock.start_unix_s is not None else time.time()
        self._elapsed_s = 0.0
        self._last_shot_id = -1
        self._states: dict[int, State] = {}  # per k_sign, for the current settings

    def _state(self, k_sign: int) -> State:
        state = self._states.get(k_sign)
        if state is None:
            position = self.mass.position
            state = State(k_sign, position, self.raman.detuning_hz, self._coils_model)  # type: ignore[arg-type]
            self._states[k_sign] = state
        return state

    def set_raman(self, cmd: RamanSettings) -> RamanSettings:
        self.raman_limits.check(cmd)
        applied = cmd.model_copy(
            update={"detuning_hz": _quantize(cmd.detuning_hz, self.sim.quantization.detuning_hz)}
        )
        with self._lock:
            self.raman = applied
            self._states.clear()
        return applied

    def move_mass(self, cmd: SourceMassSettings) -> SourceMassSettings:
        """Moves (advancing the instrument clock by the move time) and replies when done."""
        self.mass_limits.check(cmd)
        with self._lock:
            if cmd.position != self.mass.position:
                self._elapsed_s += self.sim.clock.mass_move_time_s
            self.mass = cmd
            self._states.clear()
        return cmd

    def set_coils(self, cmd: CoilSettings) -> CoilSettings:
        self.coil_limits.check(cmd)
        step = self.sim.quantization.current_a
        applied = cmd.model_copy(
            update={
                "bias_current_a": _quantize(cmd.bias_current_a, step),
                "short_current_a": _quantize(cmd.short_current_a, step),
            }
        )
        with self._lock:
            self.coils = applied
            self._coils_model = with_coil_settings(self.truth.coils, applied)
            self._states.clear()
        return applied

    def shoot(self, trigger: ShotTrigger) -> ShotResult:
        with self._lock:
            if trigger.shot_id <= self._last_shot_id:
                raise DeviceStateError(
                    f"shot_id {trigger.shot_id} not above the last one ({self._last_shot_id})"
                )
            self._last_shot_id = trigger.shot_id
            raman, mass, coils = self.raman, self.mass, self.coils
            k_sign = trigger.k_sign if trigger.k_sign is not None else raman.k_sign
            state = self._state(k_sign)
            t_s = self._elapsed_s
            self._elapsed_s += self.sim.clock.cycle_time_s
            delta, z, common = self.noise.next_shot()
            phi_u, phi_l = self.physics.phases_rad(state, delta, self._rng).tolist()
            out = self.noise.detect(phi_u + self.noise.drift_rad(t_s, k_sign), phi_l, z, common)
        return ShotResult(
            shot_id=trigger.shot_id,
            timestamp_s=self._t0_s + t_s,
            p_upper=out.p_upper,
            p_lower=out.p_lower,
            n_atoms_upper=out.n_atoms_upper,
            n_atoms_lower=out.n_atoms_lower,
            mass_position=mass.position,
            detuning_hz=raman.detuning_hz,
            k_sign=k_sign,  # type: ignore[arg-type]
            T_s=raman.T_s,
            bias_current_a=coils.bias_current_a,
            short_current_a=coils.short_current_a,
            pulse_start_after_pi_s=coils.pulse_start_after_pi_s,
            pulse_duration_s=coils.pulse_duration_s,
            pulse_enabled=coils.pulse_enabled,
        )

    def warm_up(self) -> None:
        """Build the model (k_sign of the Raman setting) and the phase terms of the initial
        settings at every mass position, so the first shots are not slow."""
        k_sign = self.raman.k_sign
        if isinstance(self.physics, PhaseTable):
            for position in ("close", "far"):
                state = State(k_sign, position, self.raman.detuning_hz, self._coils_model)
                self.physics.entry(state)
        else:
            self.physics.physics.warm_up(k_sign)
