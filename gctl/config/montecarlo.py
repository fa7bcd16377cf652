"""Settings of the Monte Carlo sensitivity study (paper, "Results"; Tables 5-7), SI units.

``ParameterErrors`` holds the stated 1-sigma error of each cloud parameter, used to turn a
sensitivity slope into a relative G uncertainty (|slope| * error / |Phi|). Its fields and their
defaults are generated from the table of cloud parameters (gctl.config.cloud_parameters, where
the defaults are explained), one field per parameter named with its SI unit (``sigma_vr_m_s``).
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, create_model, model_validator

from gctl.config.cloud_parameters import CLOUD_PARAMETERS, cloud_parameter
from gctl.config.schema import Strict


class _StatedErrors(Strict):
    """Base of ParameterErrors: the lookup by parameter name."""

    def error_si(self, parameter: str) -> float:
        """The stated error of a parameter by its table name ("sigma_vr", "z_dw", ...)."""
        return float(getattr(self, cloud_parameter(parameter).error_key))


_FIELDS: dict[str, Any] = {
    p.error_key: (float, Field(p.error_si, ge=0, description=f"{p.description}: {p.error_source}"))
    for p in CLOUD_PARAMETERS
}
ParameterErrors = create_model(
    "ParameterErrors",
    __base__=_StatedErrors,
    __module__=__name__,
    __doc__="Stated 1-sigma error per cloud parameter (names as in Tables 2 and 3), SI.",
    **_FIELDS,
)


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
