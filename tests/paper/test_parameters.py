"""The paper's Tables 2 and 3: their parameters, on the grids of the table of cloud parameters."""

from __future__ import annotations

import numpy as np
import pytest

from analysis.model.apparatus import ApparatusModel
from analysis.paper import printed as paper
from analysis.paper.parameters import paper_parameters, table_for
from gctl.config import ApparatusConfig


def test_parameter_grids_are_the_papers(
    cfg1: ApparatusConfig, model1: ApparatusModel, model2: ApparatusModel
) -> None:
    by_name = {p.name: p for p in paper_parameters(2)}
    assert tuple(by_name) == paper.TABLE2_PARAMETERS
    np.testing.assert_allclose(
        by_name["sigma_vr"].values_si(cfg1.clouds), np.arange(14, 27, 3) * 1e-3
    )
    np.testing.assert_allclose(by_name["x"].values_si(cfg1.clouds), np.linspace(-1e-3, 1e-3, 5))
    np.testing.assert_allclose(by_name["z_up"].steps_si, np.linspace(-0.2e-3, 0.2e-3, 5))
    shifted = by_name["z_dw"].clouds_at(cfg1.clouds, 0.2e-3)
    assert shifted.lower.z_m == pytest.approx(0.2e-3) and shifted.upper.z_m == 0.0
    radial = {p.name: p for p in paper_parameters(3)}
    assert tuple(radial) == paper.TABLE3_PARAMETERS
    np.testing.assert_allclose(radial["v_r"].steps_si, np.linspace(0.0, 2e-3, 5))
    assert (table_for(model1), table_for(model2)) == (2, 3)
