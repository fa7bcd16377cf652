"""The one table of cloud parameters: the stated errors, the Monte Carlo's moves and the G
budget all read it."""

from __future__ import annotations

import pytest

from analysis import gvalue
from analysis.model.montecarlo import move_clouds
from gctl.config.cloud_parameters import CLOUD_PARAMETERS, INDEPENDENT, cloud_parameter
from gctl.config.montecarlo import MonteCarloSettings, ParameterErrors
from gctl.config.schema import Clouds


def test_stated_errors_are_the_tables() -> None:
    errors = ParameterErrors()
    assert list(type(errors).model_fields) == [p.error_key for p in CLOUD_PARAMETERS]
    for p in CLOUD_PARAMETERS:
        assert errors.error_si(p.name) == p.error_si
    assert errors.error_si("sigma_vr") == 3e-3  # the paper's 3 mm/s
    override = MonteCarloSettings.model_validate({"errors": {"sigma_vr_m_s": 1e-3}})
    assert override.errors.error_si("sigma_vr") == 1e-3
    with pytest.raises(KeyError, match="no cloud parameter 'sigma_q'"):
        errors.error_si("sigma_q")


def _flat(clouds: Clouds) -> dict[str, float]:
    """Every field of ``clouds`` by its dotted path ("upper.x_m", "sigma_r_m", ...)."""
    out = {}
    for key, value in clouds.model_dump().items():
        items = value.items() if isinstance(value, dict) else [(None, value)]
        out |= {key if sub is None else f"{key}.{sub}": v for sub, v in items}
    return out


def test_every_row_moves_its_fields_and_aliases_the_same() -> None:
    base = _flat(Clouds())
    for p in CLOUD_PARAMETERS:
        moved = _flat(move_clouds(Clouds(), p, 1e-4))
        changed = {k for k in base if moved[k] != base[k]}
        assert changed == set(p.targets), p.name
        if p.alias_of is not None:
            assert cloud_parameter(p.alias_of).targets == p.targets


def test_the_budget_takes_the_independent_rows_and_their_steps() -> None:
    assert tuple(p.name for p in INDEPENDENT) == gvalue.BUDGET_PARAMETERS
    assert "r" not in gvalue.BUDGET_PARAMETERS and "v_r" not in gvalue.BUDGET_PARAMETERS
    steps = {p.name: p.fd_step_si for p in INDEPENDENT}
    assert steps["z_up"] == 1e-5 and steps["v_z"] == 1e-4 and steps["sigma_vr"] == 1e-4
