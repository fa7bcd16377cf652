"""The varied parameters of the paper's Tables 2 and 3, on their grids, and which table an
apparatus belongs to."""

from __future__ import annotations

import numpy as np

from analysis.model.apparatus import ApparatusModel, cylinders_at
from analysis.model.montecarlo import Parameter
from analysis.paper.printed import TABLE2_PARAMETERS, TABLE3_PARAMETERS
from gctl.config.cloud_parameters import cloud_parameter


def paper_parameters(table: int) -> tuple[Parameter, ...]:
    """The varied parameters of Table 2 (config I) or Table 3 (config II, and Table 7), each
    over its grid (gctl.config.cloud_parameters)."""
    names = {2: TABLE2_PARAMETERS, 3: TABLE3_PARAMETERS}[table]
    return tuple(Parameter.on_grid(cloud_parameter(name)) for name in names)


def table_for(model: ApparatusModel) -> int:
    """Table 2 for a source mass with off-axis elements (hexagonal), Table 3 if axisymmetric
    (from the config's geometry: no field is built)."""
    sm = model.cfg.source_mass
    if sm.positions.close.removed:
        raise ValueError("the close position has no source mass")
    cyl = cylinders_at(sm, sm.positions.close)
    off_axis = np.hypot(cyl.x_m, cyl.y_m) > 1e-9
    return 2 if bool(off_axis.any()) else 3
