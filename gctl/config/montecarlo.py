"""Settings of the Monte Carlo sensitivity study (paper, "Results"; Tables 5-7), SI units.

``ParameterErrors`` holds the stated 1-sigma error of each cloud parameter, used to turn a
sensitivity slope into a relative G uncertainty (|slope| * error / |Phi|). The paper states one:
3 mm/s on sigma_vr (Prevedelli et al. 2014). For the others it states none; the default is one
step of the paper's Table 2/3 grid (for sigma_vr that step is the paper's 3 mm/s), an ASSUMPTION
to be replaced by measured errors.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from gctl.config.schema import Strict


class ParameterErrors(Strict):
    """Stated 1-sigma error per varied parameter (names as in Tables 2 and 3)."""

    x_m: float = Field(0.5e-3, ge=0, description="barycentre x (both clouds): one grid step")
    y_m: float = Field(0.5e-3, ge=0, description="barycentre y (both clouds): one grid step")
    r_m: float = Field(0.5e-3, ge=0, description="radial barycentre offset: one grid step")
    z_dw_m: float = Field(0.1e-3, ge=0, description="lower-cloud start height: one grid step")
    z_up_m: float = Field(0.1e-3, ge=0, description="upper-cloud start height: one grid step")
    v_x_m_s: float = Field(0.5e-3, ge=0, description="barycentre v_x: one grid step")
    v_y_m_s: float = Field(0.5e-3, ge=0, description="barycentre v_y: one grid step")
    v_r_m_s: float = Field(0.5e-3, ge=0, description="radial barycentre velocity: one grid step")
    v_z_m_s: float = Field(0.1e-3, ge=0, description="launch velocity (both clouds): one step")
    sigma_r_m: float = Field(0.2e-3, ge=0, description="radial width: one grid step")
    sigma_z_m: float = Field(0.1e-3, ge=0, description="vertical width: one grid step")
    sigma_vr_m_s: float = Field(3e-3, ge=0, description="radial velocity width: the paper's")
    sigma_vz_m_s: float = Field(0.1e-3, ge=0, description="vertical velocity width: one step")

    def error_si(self, parameter: str) -> float:
        """The stated error of a parameter by its table name ("sigma_vr", "z_dw", ...)."""
        for suffix in ("_m", "_m_s"):
            if f"{parameter}{suffix}" in type(self).model_fields:
                return float(getattr(self, f"{parameter}{suffix}"))
        raise KeyError(f"no stated error for parameter {parameter!r}")


class MonteCarloSettings(Strict):
    """How a sensitivity study is run."""

    n_atoms: int = Field(1000, ge=2, le=1_000_000, description="atoms per cloud (paper: 1000)")
    seed: int = Field(
        0, ge=0, description="root seed: repetition k uses SeedSequence(seed).spawn(n_seeds)[k]"
    )
    sampling: Literal["plain", "matched"] = Field(
        "matched",
        description="plain: independent normals; matched: antithetic, moment-matched normals "
        "(analysis.model.montecarlo.standard_normals)",
    )
    n_seeds: int = Field(
        4,
        ge=2,
        le=100,
        description="independent repetitions (spawned from seed): their spread is the "
        "resolution of every figure; the figures themselves are those of the first seed",
    )
    offsets_rel: tuple[float, ...] = Field(
        (0.001, 0.005, 0.01),
        min_length=1,
        description="relative offsets of the compensation detuning from Delta nu_0 (paper)",
    )
    errors: ParameterErrors = ParameterErrors()

    @model_validator(mode="after")
    def _check(self) -> MonteCarloSettings:
        if self.sampling == "matched" and (self.n_atoms % 2 or self.n_atoms < 12):
            raise ValueError(f"matched sampling needs an even n_atoms >= 12 (got {self.n_atoms})")
        return self
