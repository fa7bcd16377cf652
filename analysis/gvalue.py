"""Campaign reduction, step 2: G from the measured far-minus-close phase and the model.

With the compensation phase of each block's detuning removed, the far-minus-close difference of
the ellipse phases is (the Earth's field and Phi_B are common and cancel)

    D = <phi_src,F> - <phi_src,C> = -(G / G0) S0,    S0 = <phi_src,C> - <phi_src,F>

where <.> is the cloud average (upper minus lower) computed by the model at the logged apparatus
config with G0 = constants.G_m3_kg_s2. So G = -G0 D / S0, with the statistical uncertainty of D
and a systematic budget: for each independent cloud parameter p (gctl.config.cloud_parameters,
the table the Monte Carlo and the sensitivity study use) with a stated uncertainty sigma_p
(gctl.config.montecarlo.ParameterErrors, shared with the sensitivity study),
dG/G = dM/dp sigma_p / S0, where M is the model's full far-minus-close phase at the campaign's
detunings (source plus compensation, both depend on the clouds).

Model cloud averages use moment-matched antithetic Gaussian atoms
(analysis.model.montecarlo.standard_normals): every term linear in the atom coordinates cancels
exactly and the sample covariance is the identity, which removes most of the Monte Carlo noise;
the same normals serve every parameter value (common random numbers).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import partial

import numpy as np
from pydantic import Field

from analysis.blinding import mark
from analysis.budget.build import detected_signal, direction_budget
from analysis.budget.terms import Budget, weighted_terms
from analysis.gtext import format_g
from analysis.model.apparatus import ApparatusModel, Cloud, Position
from analysis.model.cache import ModelCache
from analysis.model.mass_magnetism import susceptibility_delta_rad
from analysis.model.montecarlo import move_clouds, standard_normals
from analysis.model.trajectories import Atoms
from gctl.config.cloud_parameters import INDEPENDENT
from gctl.config.montecarlo import ParameterErrors
from gctl.config.schema import ApparatusConfig, Clouds, Strict

CODATA_2022_G = 6.67430e-11
CODATA_2022_G_REL_STD = 2.2e-5


CLOUDS: tuple[Cloud, Cloud] = ("upper", "lower")
# Cloud parameters of the systematic budget: the independent rows of the table (r and v_r,
# aliases of x and v_x, left out).
BUDGET_PARAMETERS = tuple(p.name for p in INDEPENDENT)


class AnalysisSettings(Strict):
    model_atoms: int = Field(20_000, ge=100, le=10_000_000, description="per cloud, antithetic")
    budget_atoms: int = Field(
        4_000, ge=100, le=10_000_000, description="per cloud, for the budget's derivatives"
    )
    seed: int = Field(0, ge=0)
    systematics: bool = Field(True, description="compute the systematic budget (slower)")
    uncertainties: ParameterErrors = ParameterErrors()


class CampaignModel:
    """Cloud-averaged model phases for one apparatus config, per k_eff direction; the model
    from ``models`` (the caller's cache, shared with its other users) or built here.
    ``blinded``: ``cfg`` is a blinded campaign's, and every G from it is marked so."""

    def __init__(
        self,
        cfg: ApparatusConfig,
        settings: AnalysisSettings,
        models: ModelCache | None = None,
        blinded: bool = False,
    ) -> None:
        self.cfg = cfg
        self.settings = settings
        self.blinded = blinded  # cfg is a blinded campaign's (analysis.blinding): so is its G
        self._base = models.model(cfg) if models is not None else ApparatusModel(cfg)
        self._cache: dict[tuple[Cloud, int], np.ndarray] = {}
        self._source: dict[tuple[int, Position], float] = {}
        self._factors: dict[tuple[int, float, float], float] = {}
        self._magnetic: dict[int, float] = {}

    def magnetic_delta_rad(self, k_sign: int) -> float:
        """delta = Phi_B(close) - Phi_B(far) of the source mass's stated susceptibilities
        (analysis.model.mass_magnetism), cached per direction: D + delta is the gravity's."""
        if k_sign not in self._magnetic:
            self._magnetic[k_sign] = susceptibility_delta_rad(self.model(k_sign))
        return self._magnetic[k_sign]

    def _normals(self, cloud: Cloud, n_atoms: int) -> np.ndarray:
        """Moment-matched antithetic standard normals for ``n_atoms`` atoms of ``cloud``."""
        key = (cloud, n_atoms - n_atoms % 2)
        if key not in self._cache:
            seed = (self.settings.seed, CLOUDS.index(cloud), key[1])
            self._cache[key] = standard_normals(np.random.default_rng(seed), key[1], "matched")
        return self._cache[key]

    def atoms(self, k_sign: int, cloud: Cloud) -> Atoms:
        """The model atoms of ``cloud`` (``model_atoms``, the config's clouds)."""
        return self.model(k_sign).atoms_from_normals(
            cloud, self._normals(cloud, self.settings.model_atoms)
        )

    def optics_factor(self, k: int, nu_close_hz: float, nu_far_hz: float, s0_rad: float) -> float:
        """f = S0_eff / S0 of the detected fringe (analysis.budget.optics; 1 with ideal optics),
        cached per direction and detunings: the running G pays for it once."""
        if not self.cfg.optics.enabled:
            return 1.0
        key = (k, nu_close_hz, nu_far_hz)
        if key not in self._factors:
            atoms: dict[str, Atoms] = {c: self.atoms(k, c) for c in CLOUDS}
            signal = detected_signal(self.model(k), atoms, nu_close_hz, nu_far_hz, s0_rad)
            self._factors[key] = signal.factor(signal.state)
        return self._factors[key]

    def budget_atoms(self, k_sign: int, clouds: Clouds) -> dict[str, Atoms]:
        """Both clouds' atoms for ``clouds`` from the budget's normals (``budget_atoms``)."""
        m, n = self.model(k_sign), self.settings.budget_atoms
        return {c: m.atoms_from_normals(c, self._normals(c, n), clouds) for c in CLOUDS}

    def model(self, k_sign: int) -> ApparatusModel:
        return self._base.for_k_sign(k_sign)

    def _mean(
        self,
        k: int,
        cloud: Cloud,
        position: Position,
        detuning_hz: float | None,
        clouds: Clouds | None,
        n_atoms: int | None = None,
    ) -> float:
        m = self.model(k)
        normals = self._normals(cloud, n_atoms or self.settings.model_atoms)
        atoms = m.atoms_from_normals(cloud, normals, clouds)
        phi = m.source_phase_rad(atoms, position)
        if detuning_hz is not None:
            phi = phi + m.compensation_phase_rad(atoms, detuning_hz)
        return float(phi.mean())

    def source_rad(self, k: int, position: Position, clouds: Clouds | None = None) -> float:
        """<phi_src> upper minus lower at ``position`` (cached for the config's clouds)."""
        if clouds is None and (k, position) in self._source:
            return self._source[k, position]
        phi = self._mean(k, "upper", position, None, clouds) - self._mean(
            k, "lower", position, None, clouds
        )
        if clouds is None:
            self._source[k, position] = phi
        return phi

    def radial_shift_rel(self, k: int) -> float:
        """Dubetsky's radial-gradient effect: S0 of clouds with their radial widths only
        (sigma_z = sigma_vz = 0) over the single-particle S0 on the cloud centres, minus 1. The
        model's cloud mean contains it; its uncertainty is the sigma_r and sigma_vr terms."""
        radial = self.cfg.clouds.model_copy(update={"sigma_z_m": 0.0, "sigma_vz_m_s": 0.0})
        s0 = self.source_rad(k, "close", radial) - self.source_rad(k, "far", radial)
        m = self.model(k)
        axis = m.gradiometer_source_phase_rad("close") - m.gradiometer_source_phase_rad("far")
        return s0 / axis - 1.0

    def far_minus_close_rad(
        self,
        k: int,
        nu_close_hz: float,
        nu_far_hz: float,
        clouds: Clouds | None = None,
        n_atoms: int | None = None,
    ) -> float:
        """M: the full model far-minus-close phase (source + compensation)."""

        def total(position: Position, nu: float) -> float:
            return self._mean(k, "upper", position, nu, clouds, n_atoms) - self._mean(
                k, "lower", position, nu, clouds, n_atoms
            )

        return total("far", nu_far_hz) - total("close", nu_close_hz)

    def compensation_rad(self, k: int, detuning_hz: float) -> float:
        """Cloud-mean compensation phase of the gradiometer (exactly linear in the atoms)."""
        return self.model(k).compensation_per_hz_rad() * detuning_hz

    def parameter_slopes(self, k: int, nu_close_hz: float, nu_far_hz: float) -> dict[str, float]:
        """dM/dp (rad per SI unit of p) for every budget parameter, central differences with
        common random numbers."""
        base = self.cfg.clouds
        n = self.settings.budget_atoms
        out = {}
        for p in INDEPENDENT:
            h = p.fd_step_si
            plus, minus = (
                self.far_minus_close_rad(k, nu_close_hz, nu_far_hz, move_clouds(base, p, s), n)
                for s in (h, -h)
            )
            out[p.name] = (plus - minus) / (2 * h)
        return out


@dataclass(frozen=True)
class GResult:
    G_m3_kg_s2: float
    stat_rel: float
    sys_rel: float
    G0_m3_kg_s2: float
    d_rad: float
    d_std_rad: float
    s0_rad: float
    per_k: dict[int, float] = field(default_factory=dict)
    budget: Budget | None = None
    correction_rel: float = 0.0  # G with the optics treatment over G from the plain S0, - 1
    corrections_rel: dict[str, float] = field(default_factory=dict)  # per effect
    radial_rel: float | None = None  # Dubetsky's radial-gradient effect (in the model's S0)
    magnetism_rel: float = 0.0  # G corrected for the stated susceptibilities over G without, - 1
    blinded: bool = False  # from a blinded campaign's config (analysis.blinding)

    @property
    def total_rel(self) -> float:
        return math.hypot(self.stat_rel, self.sys_rel)

    @property
    def G_std_m3_kg_s2(self) -> float:
        return self.G_m3_kg_s2 * self.total_rel

    @property
    def codata_diff_ppm(self) -> float:
        return (self.G_m3_kg_s2 / CODATA_2022_G - 1.0) * 1e6

    def formatted(self) -> str:
        """'G = 6.67430(15) x 1e-11 m^3 kg^-1 s^-2', 'BLINDED G = ...' when blinded."""
        return mark(format_g(self.G_m3_kg_s2, self.G_std_m3_kg_s2), self.blinded)


def extract_g(
    model: CampaignModel, d_by_k: dict[int, tuple[float, float, float, float]]
) -> GResult:
    """G from the measured far-minus-close differences ``{k: (D, sigma_D, nu_C, nu_F)}``,
    combined over k_eff directions by their plain mean, the k-reversal half-sum (a phase that
    does not change sign with k_eff, Phi_B of the source mass's magnetism and of the pulse's
    eddy currents, cancels in it as far as the directions' S0 are equal, whatever their
    statistical errors: inverse-variance weights w_k would leave (w+ - w-) / (w+ + w-) of it,
    24 ppm of config1-design's 1596 ppm eddy term on average over a 20-campaign study,
    docs/analysis.md); sigma_stat^2 = sum_k sigma_k^2 / n^2; D corrected for the source mass's
    stated susceptibilities (G = -G0 (D + delta) / S0, CampaignModel.magnetic_delta_rad), S0
    for the detected fringe (analysis.budget.optics) when the config's optics are enabled, and
    the budget of every stated uncertainty (analysis.budget)."""
    g0 = model.cfg.constants.G_m3_kg_s2
    st = model.settings
    per_k, plain, raw, dirs = {}, {}, {}, {}
    s0s: list[float] = []
    ds: list[float] = []
    dstd: list[float] = []
    var_k: list[float] = []
    for k, (d, sd, nu_c, nu_f) in d_by_k.items():
        s0 = model.source_rad(k, "close") - model.source_rad(k, "far")
        factor = model.optics_factor(k, nu_c, nu_f, s0)
        if st.systematics:
            slopes = model.parameter_slopes(k, nu_c, nu_f)
            atoms: dict[str, Atoms] = {c: model.atoms(k, c) for c in CLOUDS}
            mc = (st.model_atoms, st.budget_atoms, st.seed)
            dirs[k] = direction_budget(
                model.model(k),
                atoms,
                nu_c,
                nu_f,
                s0,
                slopes,
                st.uncertainties,
                mc,
                partial(model.budget_atoms, k),
            )
        plain[k] = -g0 * (d + model.magnetic_delta_rad(k)) / s0
        raw[k] = -g0 * d / s0
        per_k[k] = plain[k] / factor
        var_k.append((g0 * sd / abs(s0 * factor)) ** 2)
        s0s.append(s0)
        ds.append(d)
        dstd.append(sd)
    n = len(per_k)
    g = sum(per_k.values()) / n  # the half-sum (docstring)
    g_plain = sum(plain.values()) / n
    g_raw = sum(raw.values()) / n
    stat_rel = math.sqrt(sum(var_k)) / n / abs(g)
    # the same parameters act on every k direction; G is the directions' mean, so its
    # sensitivity is the mean of the per-k sensitivities (relative, per unit)
    budget = None
    corrections: dict[str, float] = {}
    radial = None
    if dirs:
        radial = sum(model.radial_shift_rel(k) for k in dirs) / n
        terms = weighted_terms([(1.0, dirs[k].terms) for k in dirs])
        budget = Budget(terms, tuple(model.cfg.tolerances.correlations))
        for name in dirs[next(iter(dirs))].corrections_rel:
            corrections[name] = sum(dirs[k].corrections_rel[name] for k in dirs) / n
    return GResult(
        g,
        stat_rel,
        budget.total_rel if budget is not None else 0.0,
        g0,
        float(np.mean(ds)),
        float(np.mean(dstd)),
        float(np.mean(s0s)),
        per_k,
        budget,
        g / g_plain - 1.0,
        corrections,
        radial,
        g_plain / g_raw - 1.0,
        model.blinded,
    )
