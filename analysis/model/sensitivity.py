"""One-at-a-time sensitivity study of Phi_r and Phi_B (paper, "Results"; Tables 5-7).

Each parameter takes its five values with the others at the config's centre. Common random
numbers: one set of standard normals per cloud, drawn once from the seed, serves every value of
every parameter, so the five runs of a parameter differ only by the parameter and the sampling
noise of max-minus-min largely cancels. Runs whose cloud is unchanged (the upper cloud while
z_dw varies, the centre run of every parameter) are computed once.

Figures per parameter, from the five values x_k and the run means y_k:
- max-minus-min of Phi_r (per compensation offset) and of Phi_B, in rad; / |Phi| gives G units;
- the least-squares slope sum (x - xbar)(y - ybar) / sum (x - xbar)^2, rad per SI unit;
- the relative G uncertainty |slope| * error / |Phi| for the stated parameter error;
- resolutions: the standard deviation of each figure over a bootstrap over atoms (the same
  resampled atoms for the five values, which keeps the common random numbers), and the
  independent-draw standard error of one run (the paper's "simulation standard error");
- the compensation lever: Phi_r(offset) = Phi_r(0) + offset * Phi*_0, so max-minus-min can
  differ between offsets by at most (offset spread) * (range of Phi*_0 over the five values).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from analysis.model.apparatus import ApparatusModel, Cloud
from analysis.model.montecarlo import (
    CloudPhases,
    Parameter,
    cloud_phases,
    reference_detuning_hz,
    residual_per_atom,
    signal_phase_rad,
)
from gctl.config.montecarlo import MonteCarloSettings
from gctl.config.schema import Clouds

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Figures:
    """Statistics of one phase over the five values; leading axis: offsets (or length 1)."""

    mean_rad: Array  # (k, 5) run means
    se_rad: Array  # (k, 5) independent-draw standard errors
    max_min_rad: Array  # (k,)
    max_min_resolution_rad: Array  # (k,) bootstrap standard deviation
    slope_rad_per_si: Array  # (k,)
    slope_se_rad_per_si: Array  # (k,) bootstrap standard deviation
    difference_noise_rad: Array  # (k,) bootstrap std of y_5 - y_1 (common random numbers)


@dataclass(frozen=True)
class ParameterResult:
    """Phi_r (per offset) and Phi_B figures of one varied parameter."""

    name: str
    unit: str
    values_si: Array  # (5,)
    error_si: float  # stated parameter error
    phi_r: Figures | None
    compensation_range_rad: float | None  # range of Phi*_0 over the values
    phi_b: Figures | None


@dataclass(frozen=True)
class SensitivityStudy:
    """All parameters of one study, with the references that give G units."""

    preset: str
    n_atoms: int
    seed: int
    n_bootstrap: int
    offsets_rel: tuple[float, ...]
    delta_nu0_hz: float
    phi_rad: float  # |Phi|: divide a phase by it for G units
    rows: tuple[ParameterResult, ...]

    def row(self, name: str) -> ParameterResult:
        for r in self.rows:
            if r.name == name:
                return r
        raise KeyError(name)


def _slope(x: Array, y: Array) -> Array:
    """Least-squares slope of y (..., n) against x (n,)."""
    dx = x - x.mean()
    return ((y - y.mean(axis=-1, keepdims=True)) * dx).sum(axis=-1) / (dx * dx).sum()


def figures(x: Array, up: Array, dw: Array, w_up: Array, w_dw: Array) -> Figures:
    """Figures of per-atom phases ``up``, ``dw`` of shape (k, 5, N) against values ``x`` (5,).

    ``w_up``, ``w_dw``: bootstrap counts (B, N) (multinomial, each row sums to N).
    """
    n_up, n_dw = up.shape[-1], dw.shape[-1]
    mean = up.mean(axis=-1) - dw.mean(axis=-1)
    se = np.sqrt(up.var(axis=-1, ddof=1) / n_up + dw.var(axis=-1, ddof=1) / n_dw)
    boot = up @ w_up.T / n_up - dw @ w_dw.T / n_dw  # (k, 5, B)
    boot_max_min = boot.max(axis=1) - boot.min(axis=1)  # (k, B)
    boot_slope = _slope(x, np.moveaxis(boot, 1, -1))  # (k, B)
    return Figures(
        mean_rad=mean,
        se_rad=se,
        max_min_rad=mean.max(axis=1) - mean.min(axis=1),
        max_min_resolution_rad=boot_max_min.std(axis=-1, ddof=1),
        slope_rad_per_si=_slope(x, mean),
        slope_se_rad_per_si=boot_slope.std(axis=-1, ddof=1),
        difference_noise_rad=(boot[:, -1] - boot[:, 0]).std(axis=-1, ddof=1),
    )


def _cloud_key(cloud: Cloud, clouds: Clouds) -> tuple[object, ...]:
    """What the atoms of one cloud depend on (given the normals)."""
    off = clouds.upper if cloud == "upper" else clouds.lower
    widths = (clouds.sigma_r_m, clouds.sigma_z_m, clouds.sigma_vr_m_s, clouds.sigma_vz_m_s)
    return (cloud, tuple(off.model_dump().values()), widths)


class _Runner:
    """Per-atom phases with common random numbers, cached per distinct cloud."""

    def __init__(self, model: ApparatusModel, settings: MonteCarloSettings, magnetic: bool) -> None:
        self.model = model
        self.magnetic = magnetic
        atoms_seq, boot_seq = np.random.SeedSequence(settings.seed).spawn(2)
        rng = np.random.default_rng(atoms_seq)
        n = settings.n_atoms
        self.xi = {"upper": rng.standard_normal((6, n)), "lower": rng.standard_normal((6, n))}
        boot = np.random.default_rng(boot_seq)
        p = np.full(n, 1.0 / n)
        self.w_up = boot.multinomial(n, p, size=settings.n_bootstrap).astype(float)
        self.w_dw = boot.multinomial(n, p, size=settings.n_bootstrap).astype(float)
        self.delta_nu0_hz = reference_detuning_hz(model)
        self._cache: dict[tuple[object, ...], CloudPhases] = {}

    def phases(self, cloud: Cloud, clouds: Clouds) -> CloudPhases:
        key = _cloud_key(cloud, clouds)
        if key not in self._cache:
            self._cache[key] = cloud_phases(
                self.model, cloud, self.xi[cloud], clouds, self.delta_nu0_hz, self.magnetic
            )
        return self._cache[key]


def _parameter_result(
    runner: _Runner, p: Parameter, settings: MonteCarloSettings
) -> ParameterResult:
    base = runner.model.cfg.clouds
    variants = [p.clouds_at(base, s) for s in p.steps_si]
    up = [runner.phases("upper", c) for c in variants]
    dw = [runner.phases("lower", c) for c in variants]
    x = p.values_si(base)
    offsets = settings.offsets_rel
    res_up = np.stack([residual_per_atom(a, offsets) for a in up], axis=1)  # (k, 5, N)
    res_dw = np.stack([residual_per_atom(a, offsets) for a in dw], axis=1)
    comp = np.array(
        [a.compensation_rad.mean() - b.compensation_rad.mean() for a, b in zip(up, dw, strict=True)]
    )
    phi_b = None
    if runner.magnetic:
        mag_up = np.stack([a.magnetic_rad for a in up])[None]
        mag_dw = np.stack([b.magnetic_rad for b in dw])[None]
        phi_b = figures(x, mag_up, mag_dw, runner.w_up, runner.w_dw)
    return ParameterResult(
        name=p.name,
        unit=p.unit,
        values_si=x,
        error_si=settings.errors.error_si(p.name),
        phi_r=figures(x, res_up, res_dw, runner.w_up, runner.w_dw),
        compensation_range_rad=float(comp.max() - comp.min()),
        phi_b=phi_b,
    )


def sensitivity_study(
    model: ApparatusModel,
    parameters: Iterable[Parameter],
    settings: MonteCarloSettings | None = None,
    magnetic: bool = False,
    progress: Callable[[int], object] | None = None,
) -> SensitivityStudy:
    """Vary each parameter over its values (others central) with common random numbers.

    ``magnetic`` adds Phi_B (per-atom Zeeman phase; ~10x the cost of gravity). ``progress`` is
    called with 1 after each parameter (e.g. tqdm's ``update``).
    """
    settings = settings or MonteCarloSettings()
    runner = _Runner(model, settings, magnetic)
    rows = []
    for p in parameters:
        rows.append(_parameter_result(runner, p, settings))
        if progress is not None:
            progress(1)
    return SensitivityStudy(
        preset=model.cfg.name,
        n_atoms=settings.n_atoms,
        seed=settings.seed,
        n_bootstrap=settings.n_bootstrap,
        offsets_rel=tuple(settings.offsets_rel),
        delta_nu0_hz=runner.delta_nu0_hz,
        phi_rad=signal_phase_rad(model),
        rows=tuple(rows),
    )
