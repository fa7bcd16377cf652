"""One-at-a-time sensitivity study of Phi_r and Phi_B (paper, "Results"; Tables 5-7).

Each parameter takes its five values with the others at the config's centre. Common random
numbers: one set of standard normals per cloud (montecarlo.standard_normals, moment-matched by
default) serves every value of every parameter, so the five runs of a parameter differ only by
the parameter and the sampling noise of max-minus-min largely cancels. Runs whose cloud is
unchanged (the upper cloud while z_dw varies, the centre run of every parameter) are computed
once.

Figures per parameter, from the five values x_k and the run means y_k (first seed):
- max-minus-min of Phi_r (per compensation offset) and of Phi_B, in rad; / |Phi| gives G units;
- the least-squares slope sum (x - xbar)(y - ybar) / sum (x - xbar)^2, rad per SI unit;
- the relative G uncertainty |slope| * error / |Phi| for the stated parameter error;
- resolutions: the standard deviation of each figure over ``n_seeds`` independent repetitions
  (each a full 1000-atom study), i.e. the resolution of one study, and the per-atom standard
  error of one run as if its atoms were independent (the paper's "simulation standard error");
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
    standard_normals,
)
from gctl.config.montecarlo import MonteCarloSettings
from gctl.config.schema import Clouds

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Figures:
    """Statistics of one phase over the five values; leading axis: offsets (or length 1)."""

    mean_rad: Array  # (k, 5) run means
    se_rad: Array  # (k, 5) per-atom standard errors (independent atoms assumed)
    max_min_rad: Array  # (k,)
    max_min_resolution_rad: Array  # (k,) standard deviation over seeds
    slope_rad_per_si: Array  # (k,)
    slope_se_rad_per_si: Array  # (k,) standard deviation over seeds
    difference_noise_rad: Array  # (k,) std over seeds of y_5 - y_1 (common random numbers)
    mean_noise_rad: Array  # (k,) std over seeds of the centre run's mean y_3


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
    n_seeds: int
    sampling: str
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


def figures(x: Array, up: Array, dw: Array) -> Figures:
    """Figures of per-atom phases ``up``, ``dw`` of shape (S, k, 5, N) (S seeds, the first
    reported, all for the resolutions) against the values ``x`` (5,)."""
    n_up, n_dw = up.shape[-1], dw.shape[-1]
    mean = up.mean(axis=-1) - dw.mean(axis=-1)  # (S, k, 5)
    se = np.sqrt(up[0].var(axis=-1, ddof=1) / n_up + dw[0].var(axis=-1, ddof=1) / n_dw)
    max_min = mean.max(axis=-1) - mean.min(axis=-1)  # (S, k)
    slope = _slope(x, mean)  # (S, k)
    return Figures(
        mean_rad=mean[0],
        se_rad=se,
        max_min_rad=max_min[0],
        max_min_resolution_rad=max_min.std(axis=0, ddof=1),
        slope_rad_per_si=slope[0],
        slope_se_rad_per_si=slope.std(axis=0, ddof=1),
        difference_noise_rad=(mean[..., -1] - mean[..., 0]).std(axis=0, ddof=1),
        mean_noise_rad=mean[..., 2].std(axis=0, ddof=1),
    )


def _cloud_key(cloud: Cloud, clouds: Clouds) -> tuple[object, ...]:
    """What the atoms of one cloud depend on (given the normals)."""
    off = clouds.upper if cloud == "upper" else clouds.lower
    widths = (clouds.sigma_r_m, clouds.sigma_z_m, clouds.sigma_vr_m_s, clouds.sigma_vz_m_s)
    return (cloud, tuple(off.model_dump().values()), widths)


class _Runner:
    """Per-atom phases of one seed with common random numbers, cached per distinct cloud."""

    def __init__(
        self,
        model: ApparatusModel,
        settings: MonteCarloSettings,
        seed: int,
        magnetic: bool,
        delta_nu0_hz: float,
    ) -> None:
        self.model = model
        self.magnetic = magnetic
        self.delta_nu0_hz = delta_nu0_hz
        rng = np.random.default_rng(seed)
        n, how = settings.n_atoms, settings.sampling
        self.xi = {c: standard_normals(rng, n, how) for c in ("upper", "lower")}
        self._cache: dict[tuple[object, ...], CloudPhases] = {}

    def phases(self, cloud: Cloud, clouds: Clouds) -> CloudPhases:
        key = _cloud_key(cloud, clouds)
        if key not in self._cache:
            self._cache[key] = cloud_phases(
                self.model, cloud, self.xi[cloud], clouds, self.delta_nu0_hz, self.magnetic
            )
        return self._cache[key]


def _parameter_result(
    runners: list[_Runner], p: Parameter, settings: MonteCarloSettings
) -> ParameterResult:
    base = runners[0].model.cfg.clouds
    variants = [p.clouds_at(base, step) for step in p.steps_si]
    offsets = settings.offsets_rel
    up = [[r.phases("upper", c) for c in variants] for r in runners]  # [seed][value]
    dw = [[r.phases("lower", c) for c in variants] for r in runners]

    def stack(per_seed: list[list[CloudPhases]], fn: Callable[[CloudPhases], Array]) -> Array:
        return np.stack([np.stack([fn(a) for a in values], axis=-2) for values in per_seed])

    def residual(a: CloudPhases) -> Array:
        return residual_per_atom(a, offsets)

    def magnetic(a: CloudPhases) -> Array:
        assert a.magnetic_rad is not None
        return a.magnetic_rad[None]

    x = p.values_si(base)
    comp = np.array(
        [
            a.compensation_rad.mean() - b.compensation_rad.mean()
            for a, b in zip(up[0], dw[0], strict=True)
        ]
    )
    phi_b = None
    if runners[0].magnetic:
        phi_b = figures(x, stack(up, magnetic), stack(dw, magnetic))
    return ParameterResult(
        name=p.name,
        unit=p.unit,
        values_si=x,
        error_si=settings.errors.error_si(p.name),
        phi_r=figures(x, stack(up, residual), stack(dw, residual)),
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
    """Vary each parameter over its values (others central) with common random numbers, for
    ``settings.n_seeds`` seeds (the first reported, all for the resolutions).

    ``magnetic`` adds Phi_B (per-atom Zeeman phase; ~10x the cost of gravity). ``progress`` is
    called with 1 after each parameter (e.g. tqdm's ``update``).
    """
    settings = settings or MonteCarloSettings()
    nu0 = reference_detuning_hz(model)
    seeds = range(settings.seed, settings.seed + settings.n_seeds)
    runners = [_Runner(model, settings, seed, magnetic, nu0) for seed in seeds]
    rows = []
    for p in parameters:
        rows.append(_parameter_result(runners, p, settings))
        if progress is not None:
            progress(1)
    return SensitivityStudy(
        preset=model.cfg.name,
        n_atoms=settings.n_atoms,
        seed=settings.seed,
        n_seeds=settings.n_seeds,
        sampling=settings.sampling,
        offsets_rel=tuple(settings.offsets_rel),
        delta_nu0_hz=nu0,
        phi_rad=signal_phase_rad(model),
        rows=tuple(rows),
    )
