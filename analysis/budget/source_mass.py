"""Source-mass terms of the budget: one per error source of the copies' parameters
(analysis.budget.covariance: per-copy position, radii, height, density spread; each group's
weighed mass; the common modes), and each copy's density gradient.

Per copy j (a disk of a stack, a ring, the platform; a hollow copy is its outer solid cylinder
minus its inner one, both moved together) the gradiometer phase Phi_j (close minus far, upper
minus lower, on the clouds' nominal centres) comes from the exact element sum
(analysis.model.gravity.ExactField.potential_per_element). S0 = sum_j Phi_j, and G ~ 1/S0, so

    d(G/G)/dp_j = -(dPhi_j/dp_j) / S0

with dPhi_j/dp_j by central differences (10 um steps: the phase's curvature scale is the
distance to the atoms, >= 0.1 m), all copies moved at once (a copy's phase depends on its own
parameters only). A density scale of copy j gives -Phi_j / S0 per unit; a linear density gradient
gamma (1/m, along axis a) gives the copy a mass dipole M gamma I_a about its centre, which to
dipole order is a displacement by gamma I_a, I_z = h^2 / 12, I_x = I_y = (R_o^2 + R_i^2) / 4. The
copies of one source are independent: its contribution is the root sum of squares over its
columns (a common mode has one). The weighed mass of a group scales all of its copies together:
-sum_j Phi_j / S0.

The cloud-mean sensitivities differ from these single-particle ones by O(sigma_cloud^2 / L^2)
~ 1e-3 relative (L >= 0.1 m the distance to the copies), far below the stated errors' accuracy.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from analysis.budget.covariance import (
    PARAMS,
    Source,
    X,
    Y,
    Z,
    sources,
)
from analysis.budget.terms import Term
from analysis.model.air import AirContrast, in_air
from analysis.model.apparatus import ApparatusModel, Position, cylinders_at
from analysis.model.geometry import Cylinders
from analysis.model.gravity import ExactField
from analysis.model.interferometer import exact_phase_rad
from analysis.model.trajectories import Atoms
from gctl.config.schema import SourceMass

Array = NDArray[np.float64]
STEP_M = 1e-5
NAN = float("nan")


@dataclass(frozen=True)
class Copies:
    """The copies of the source mass: which copy each primitive cylinder belongs to (the
    order of analysis.model.geometry.expand), the copies' group, second moments."""

    primitive_copy: NDArray[np.int64]
    copy_group: NDArray[np.int64]
    moment_z_m2: Array
    moment_r_m2: Array
    primitive_inner: NDArray[np.bool_]  # the inner (subtracted) cylinder of a hollow copy

    @classmethod
    def of(cls, source: SourceMass) -> Copies:
        prim, group, mz, mr, inner = [], [], [], [], []
        offset = 0
        for g, el in enumerate(source.elements):
            n = el.n_z * el.n_phi
            ids = offset + np.arange(n)
            prim.append(ids)
            inner.append(np.zeros(n, dtype=bool))
            if el.radius_inner_m > 0.0:
                prim.append(ids)
                inner.append(np.ones(n, dtype=bool))
            group += [g] * n
            mz += [el.height_m**2 / 12.0] * n
            mr += [(el.radius_outer_m**2 + el.radius_inner_m**2) / 4.0] * n
            offset += n
        return cls(
            np.concatenate(prim), np.array(group), np.array(mz), np.array(mr), np.concatenate(inner)
        )

    @property
    def n(self) -> int:
        return len(self.copy_group)


def _moved(cyl: Cylinders, what: str, h: float, inner: NDArray[np.bool_]) -> Cylinders:
    if what in ("x", "y", "z"):
        return cyl.translated(*(h if a == what else 0.0 for a in "xyz"))
    if what in ("radius_outer", "radius_inner"):
        sel = inner if what == "radius_inner" else ~inner
        return replace(cyl, radius_m=cyl.radius_m + h * sel)
    return replace(cyl, height_m=cyl.height_m + h)


class CopyPhases:
    """Phi_j and dPhi_j/dp_j of every copy for one model (one k_eff direction)."""

    def __init__(self, model: ApparatusModel) -> None:
        self.model = model
        self.source = model.cfg.source_mass
        self.copies = Copies.of(self.source)
        up, dw = model.nominal_atoms("upper"), model.nominal_atoms("lower")
        self._atoms = Atoms(*(np.concatenate([getattr(up, f), getattr(dw, f)]) for f in FIELDS))

    def _phase(self, position: Position, what: str | None, h: float) -> Array:
        pos = getattr(self.source.positions, position)
        if pos.removed:
            return np.zeros(self.copies.n)
        cyl = in_air(cylinders_at(self.source, pos), AirContrast.of(self.model.cfg.air))
        if what is not None:
            cyl = _moved(cyl, what, h, self.copies.primitive_inner)
        m = self.model
        field = ExactField(cyl, m.cfg.constants.G_m3_kg_s2, m.cfg.numerics.exact_azimuth_nodes)
        per = exact_phase_rad(
            field, self._atoms, m.timing, m.quadrature, m.m_over_hbar_s_m2, per_element=True
        )
        grad = per[0] - per[1]  # upper minus lower
        n = self.copies.n
        out = np.bincount(self.copies.primitive_copy, weights=grad, minlength=n).astype(np.float64)
        return out

    def signal(self, what: str | None = None, h: float = 0.0) -> Array:
        """Phi_j close minus far."""
        return self._phase("close", what, h) - self._phase("far", what, h)

    def slope(self, what: str) -> Array:
        return (self.signal(what, STEP_M) - self.signal(what, -STEP_M)) / (2.0 * STEP_M)


FIELDS = ("x_m", "y_m", "z_m", "vx_m_s", "vy_m_s", "vz_m_s")


def _rss(a: Array) -> float:
    return float(np.sqrt(np.sum(a * a)))


def copy_sensitivities(cp: CopyPhases, s0_rad: float) -> Array:
    """d(G/G)/dp of every copy parameter, p in the order of analysis.budget.covariance (7N)."""
    slopes = [-cp.slope(w) / s0_rad for w in PARAMS[:-1]]
    return np.concatenate([*slopes, -cp.signal() / s0_rad])


def _gradient_sensitivities(cp: CopyPhases, sens: Array) -> Array:
    """A density gradient gamma along axis a: a displacement gamma I_a (dipole order)."""
    n = cp.copies.n
    return np.concatenate(
        [
            sens[X * n : (X + 1) * n] * cp.copies.moment_r_m2,
            sens[Y * n : (Y + 1) * n] * cp.copies.moment_r_m2,
            sens[Z * n : (Z + 1) * n] * cp.copies.moment_z_m2,
        ]
    )


def source_terms(sens: Array, srcs: list[Source]) -> list[Term]:
    """One term per error source: D^T s (one column: signed) or its root sum of squares."""
    out = []
    for src in srcs:
        per = src.directions.T @ sens
        s = float(per[0]) if src.copies == 1 else _rss(per)
        value = 1.0 if src.unit == "rel" and src.copies == 1 else NAN
        out.append(
            Term(src.name, "source mass", src.unit, value, src.sigma, s, src.copies, note=src.note)
        )
    return out


def source_mass_terms(model: ApparatusModel, s0_rad: float) -> list[Term]:
    """The source-mass terms of the budget, for the campaign's S0 (cloud mean)."""
    tol = model.cfg.tolerances
    cp = CopyPhases(model)
    sens = copy_sensitivities(cp, s0_rad)
    terms = source_terms(sens, sources(model.cfg.source_mass, tol))
    gradient = _gradient_sensitivities(cp, sens)
    for g, el in enumerate(model.cfg.source_mass.elements):
        sel = cp.copies.copy_group == g
        terms.append(
            Term(
                f"{el.name}: density gradient",
                "source mass",
                "1/m",
                NAN,
                tol.density_gradient_rel_m,
                _rss(gradient[np.tile(sel, 3)]),
                int(sel.sum()),
                note="each axis, as a dipole displacement",
            )
        )
    return terms
