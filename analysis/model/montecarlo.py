"""Monte Carlo of the gradiometer: Gaussian clouds and the residual phase Phi_r of one run.

A run draws the two clouds of the paper's Tables 2-3 (ApparatusModel.atoms_from_normals: each
coordinate Gaussian, x and y with sigma_r, vx and vy with sigma_vr, radially symmetric; the
barycentre offsets from the config) and computes, per atom, the source-mass phase and the
compensation phase at the detuning Delta nu = Delta nu_0 (1 + offset):

    Phi_r = <phi_src + phi*>_upper - <phi_src + phi*>_lower

(paper, "Source mass gravity field"; the Earth cancels in close-minus-far and is excluded).
Delta nu_0 is the paper's: the single-particle on-axis value at the nominal centres with the
source mass alone, computed once (``reference_detuning_hz``) and kept fixed while cloud
parameters vary. phi* is linear in Delta nu, so every offset reuses the same per-atom phases.
Optionally the per-atom magnetic phase gives Phi_B = <phi_B>_upper - <phi_B>_lower.

Varied parameters (Tables 2, 3): ``Parameter`` moves named fields of the Clouds config by steps
from the config's own value. x, y, v_x, v_y, v_z and the widths apply to both clouds; z_dw to
the lower cloud, z_up to the upper; config II's r and v_r are offsets along x (its cylindrical
symmetry makes the direction irrelevant).
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from analysis.model.apparatus import ApparatusModel, Cloud, cylinders_at
from analysis.model.paper_tables import TABLE2_GRID, TABLE3_GRID, Grid
from gctl.config.schema import ApparatusConfig, Clouds

Array = NDArray[np.float64]
Sampling = Literal["plain", "matched"]
UNIT_SI = {"mm": 1e-3, "mm/s": 1e-3}

# Which Clouds fields each named parameter moves (dotted paths into Clouds).
TARGETS: dict[str, tuple[str, ...]] = {
    "x": ("upper.x_m", "lower.x_m"),
    "y": ("upper.y_m", "lower.y_m"),
    "r": ("upper.x_m", "lower.x_m"),
    "z_dw": ("lower.z_m",),
    "z_up": ("upper.z_m",),
    "v_x": ("upper.vx_m_s", "lower.vx_m_s"),
    "v_y": ("upper.vy_m_s", "lower.vy_m_s"),
    "v_r": ("upper.vx_m_s", "lower.vx_m_s"),
    "v_z": ("upper.vz_m_s", "lower.vz_m_s"),
    "sigma_r": ("sigma_r_m",),
    "sigma_z": ("sigma_z_m",),
    "sigma_vr": ("sigma_vr_m_s",),
    "sigma_vz": ("sigma_vz_m_s",),
}


MODELS_PER_PROCESS = 4
_models: OrderedDict[str, ApparatusModel] = OrderedDict()
_models_lock = threading.Lock()


def _keep(key: str, model: ApparatusModel) -> ApparatusModel:
    """Store ``model`` as the most recently used (the lock held)."""
    _models[key] = model
    _models.move_to_end(key)
    while len(_models) > MODELS_PER_PROCESS:
        _models.popitem(last=False)
    return model


def model_for(config_json: str) -> ApparatusModel:
    """The model of a config given as ``ApparatusConfig.model_dump_json()``, built once per
    process (field maps take seconds) and kept for the next job; the least recently used of
    more than MODELS_PER_PROCESS is dropped."""
    with _models_lock:
        model = _models.get(config_json)
        if model is None:
            model = ApparatusModel(ApparatusConfig.model_validate_json(config_json))
        return _keep(config_json, model)


def share_model(model: ApparatusModel) -> str:
    """Cache ``model`` in this process (jobs run inline reuse it); returns the key for jobs."""
    key = model.cfg.model_dump_json()
    with _models_lock:
        _keep(key, model)
    return key


def _get(clouds: Clouds, path: str) -> float:
    node: object = clouds
    for part in path.split("."):
        node = getattr(node, part)
    return float(node)  # type: ignore[arg-type]


def _set(clouds: Clouds, path: str, value: float) -> Clouds:
    head, _, rest = path.partition(".")
    if not rest:
        return clouds.model_copy(update={head: value})
    section = getattr(clouds, head)
    return clouds.model_copy(update={head: section.model_copy(update={rest: value})})


@dataclass(frozen=True)
class Parameter:
    """A cloud parameter varied over steps (SI) from the config's value."""

    name: str
    unit: str  # display unit of tables: "mm" or "mm/s"
    steps_si: tuple[float, ...]
    targets: tuple[str, ...]

    @classmethod
    def from_grid(cls, name: str, grid: Grid) -> Parameter:
        scale = UNIT_SI[grid.unit]
        steps = tuple((v - grid.centre) * scale for v in grid.values)
        return cls(name, grid.unit, steps, TARGETS[name])

    @property
    def unit_si(self) -> float:
        """SI value of one display unit (1e-3 for mm and mm/s)."""
        return UNIT_SI[self.unit]

    def centre_si(self, clouds: Clouds) -> float:
        """The config's value of the parameter (of its first target)."""
        return _get(clouds, self.targets[0])

    def values_si(self, clouds: Clouds) -> Array:
        """The varied values: centre + steps."""
        return self.centre_si(clouds) + np.asarray(self.steps_si)

    def clouds_at(self, clouds: Clouds, step_si: float) -> Clouds:
        """``clouds`` with every target moved by ``step_si`` from its own value."""
        for path in self.targets:
            clouds = _set(clouds, path, _get(clouds, path) + step_si)
        return clouds


def paper_parameters(table: int) -> tuple[Parameter, ...]:
    """The varied parameters of Table 2 (config I) or Table 3 (config II, and Table 7)."""
    grids = {2: TABLE2_GRID, 3: TABLE3_GRID}[table]
    return tuple(Parameter.from_grid(name, grid) for name, grid in grids.items())


def table_for(model: ApparatusModel) -> int:
    """Table 2 for a source mass with off-axis elements (hexagonal), Table 3 if axisymmetric
    (from the config's geometry: no field is built)."""
    sm = model.cfg.source_mass
    if sm.positions.close.removed:
        raise ValueError("the close position has no source mass")
    cyl = cylinders_at(sm, sm.positions.close)
    off_axis = np.hypot(cyl.x_m, cyl.y_m) > 1e-9
    return 2 if bool(off_axis.any()) else 3


def reference_detuning_hz(model: ApparatusModel) -> float:
    """The paper's Delta nu_0: single particle on axis at the nominal centres, source mass only
    (close minus far; far removed in the presets), so Phi + Phi*(Delta nu_0) = 0 there."""
    phi = model.gradiometer_source_phase_rad("close") - model.gradiometer_source_phase_rad("far")
    return -phi / model.compensation_per_hz_rad()


def signal_phase_rad(model: ApparatusModel) -> float:
    """|Phi|, the single-particle source-mass signal (close minus far): 1 G unit of phase."""
    return abs(
        model.gradiometer_source_phase_rad("close") - model.gradiometer_source_phase_rad("far")
    )


def standard_normals(rng: np.random.Generator, n: int, sampling: Sampling = "plain") -> Array:
    """Standard normals of shape (6, n) for one cloud.

    "plain": independent draws. "matched": n/2 draws h whitened to w = L^-1 h with
    L L^T = h h^T / (n/2) (Cholesky), then the antithetic pairs [w, -w]: the sample mean is 0
    and the sample covariance the identity exactly, all odd moments vanish. Phases are smooth,
    mostly quadratic functions of the normals, so this removes most of the sampling noise of
    a run (a variance-reduction scheme; the atoms are no longer independent, so the per-atom
    standard error overstates the noise: use the spread over seeds).
    """
    if sampling == "plain":
        return rng.standard_normal((6, n))
    if n % 2 or n < 12:
        raise ValueError(f"matched sampling needs an even number of atoms >= 12 (got {n})")
    h = rng.standard_normal((6, n // 2))
    w = np.linalg.solve(np.linalg.cholesky(h @ h.T / h.shape[1]), h)
    return np.concatenate([w, -w], axis=1)


@dataclass(frozen=True)
class CloudPhases:
    """Per-atom phases of one cloud (rad), shape (N,)."""

    source_rad: Array  # source mass, close minus far
    compensation_rad: Array  # phi* at the reference detuning Delta nu_0
    magnetic_rad: Array | None


def cloud_phases(
    model: ApparatusModel,
    cloud: Cloud,
    xi: Array,
    clouds: Clouds,
    delta_nu0_hz: float,
    magnetic: bool = False,
) -> CloudPhases:
    """Per-atom phases of ``cloud`` drawn from the standard normals ``xi`` (6, N)."""
    atoms = model.atoms_from_normals(cloud, xi, clouds)
    source = model.source_phase_rad(atoms, "close") - model.source_phase_rad(atoms, "far")
    return CloudPhases(
        source_rad=source,
        compensation_rad=model.compensation_phase_rad(atoms, delta_nu0_hz),
        magnetic_rad=model.magnetic_phase_rad(atoms) if magnetic else None,
    )


@dataclass(frozen=True)
class RunResult:
    """One Monte Carlo run: Phi_r per compensation offset, with standard errors."""

    offsets_rel: tuple[float, ...]
    phi_r_rad: Array  # (n_offsets,)
    phi_r_se_rad: Array  # standard error of the mean, independent atoms
    phi_b_rad: float | None
    phi_b_se_rad: float | None


def residual_per_atom(phases: CloudPhases, offsets_rel: tuple[float, ...]) -> Array:
    """phi_src + (1 + offset) phi*(Delta nu_0) per atom, shape (n_offsets, N)."""
    scale = 1.0 + np.asarray(offsets_rel)[:, None]
    return phases.source_rad[None, :] + scale * phases.compensation_rad[None, :]


def _difference(up: Array, dw: Array) -> tuple[Array, Array]:
    """Mean difference over the last axis and its standard error (independent samples)."""
    mean = up.mean(axis=-1) - dw.mean(axis=-1)
    var = up.var(axis=-1, ddof=1) / up.shape[-1] + dw.var(axis=-1, ddof=1) / dw.shape[-1]
    return mean, np.sqrt(var)


def run(
    model: ApparatusModel,
    rng: np.random.Generator,
    offsets_rel: tuple[float, ...] = (0.001, 0.005, 0.01),
    clouds: Clouds | None = None,
    n_atoms: int | None = None,
    magnetic: bool = False,
    delta_nu0_hz: float | None = None,
    sampling: Sampling = "plain",
) -> RunResult:
    """One run: both clouds drawn from ``rng`` (n_atoms per cloud, default the config's); the
    standard errors assume plain sampling."""
    clouds = clouds or model.cfg.clouds
    n = n_atoms if n_atoms is not None else clouds.n_atoms
    nu0 = reference_detuning_hz(model) if delta_nu0_hz is None else delta_nu0_hz
    up = cloud_phases(model, "upper", standard_normals(rng, n, sampling), clouds, nu0, magnetic)
    dw = cloud_phases(model, "lower", standard_normals(rng, n, sampling), clouds, nu0, magnetic)
    phi_r, se = _difference(residual_per_atom(up, offsets_rel), residual_per_atom(dw, offsets_rel))
    phi_b = se_b = None
    if up.magnetic_rad is not None and dw.magnetic_rad is not None:
        b, b_se = _difference(up.magnetic_rad, dw.magnetic_rad)
        phi_b, se_b = float(b), float(b_se)
    return RunResult(tuple(offsets_rel), phi_r, se, phi_b, se_b)
