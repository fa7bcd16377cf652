"""Device settings of an apparatus config, as protocol messages, and back."""

from __future__ import annotations

from gctl.config.schema import ApparatusConfig, Coils
from gctl.protocol.messages import CoilSettings, RamanSettings


def raman_settings(cfg: ApparatusConfig) -> RamanSettings:
    i = cfg.interferometer
    return RamanSettings(detuning_hz=i.raman_detuning_hz, k_sign=i.k_sign, T_s=i.T_s)


def coil_settings(coils: Coils) -> CoilSettings:
    return CoilSettings(
        bias_current_a=coils.bias.current_a,
        short_current_a=coils.short.current_a,
        pulse_start_after_pi_s=coils.pulse_start_after_pi_s,
        pulse_duration_s=coils.pulse_duration_s,
        pulse_enabled=coils.pulse_enabled,
    )


def with_coil_settings(coils: Coils, s: CoilSettings) -> Coils:
    """``coils`` (geometry from the config) with the currents and pulse window of ``s``."""
    return coils.model_copy(
        update={
            "bias": coils.bias.model_copy(update={"current_a": s.bias_current_a}),
            "short": coils.short.model_copy(update={"current_a": s.short_current_a}),
            "pulse_start_after_pi_s": s.pulse_start_after_pi_s,
            "pulse_duration_s": s.pulse_duration_s,
            "pulse_enabled": s.pulse_enabled,
        }
    )
