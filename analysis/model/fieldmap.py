"""On-axis field map: U0(z) and its even derivatives, tabulated, with the Laplace series in r.

Near the axis, the azimuthal average of any potential that obeys Laplace's equation is

    U(r, z) = sum_n (-1)^n (r/2)^(2n) / (n!)^2 * U0^(2n)(z)
            = U0 - r^2/4 U0'' + r^4/64 U0'''' - r^6/2304 U0^(6) + ...

The non-axisymmetric part of a hexagonal source starts at r^6 cos(6 phi) and is neglected; the
map is validated against the exact element sum before use (``max_relative_error``).

Each U0^(2n) comes from the exact kernels at Chebyshev points of each segment and is stored as
a Chebyshev series per segment (U0 is analytic on the axis, away from matter, so the series
converge geometrically); coefficients below round-off are dropped.
"""

from __future__ import annotations

from dataclasses import dataclass
from math import factorial

import numpy as np
from numpy.typing import NDArray

from analysis.model.gravity import ExactField

Array = NDArray[np.float64]


def _chebyshev_coefficients(values: Array) -> Array:
    """Coefficients c_j of f(u) = sum_j c_j T_j(u) from values at u_i = cos(pi (i+1/2)/N).

    ``values`` has shape (..., N); discrete orthogonality of T_j at those points.
    """
    n = values.shape[-1]
    i = np.arange(n) + 0.5
    basis = np.cos(np.pi * np.outer(np.arange(n), i) / n)  # (j, i)
    coef = (2.0 / n) * values @ basis.T
    coef[..., 0] *= 0.5
    return coef


def _clenshaw(coef: Array, u: Array) -> Array:
    """sum_j coef[:, j] T_j(u) for per-point coefficient rows ``coef`` of shape (P, n)."""
    b1 = np.zeros_like(u)
    b2 = np.zeros_like(u)
    two_u = 2.0 * u
    for j in range(coef.shape[1] - 1, 0, -1):
        b1, b2 = coef[:, j] + two_u * b1 - b2, b1
    return coef[:, 0] + u * b1 - b2


@dataclass(frozen=True)
class FieldMap:
    """Tabulated on-axis derivatives on [z_min_m, z_max_m] (source-mass frame)."""

    z_min_m: float
    segment_m: float
    coefficients: tuple[Array, ...]  # one (n_segments, n_terms) array per order 2n
    G_m3_kg_s2: float

    @classmethod
    def build(
        cls,
        field: ExactField,
        z_min_m: float,
        z_max_m: float,
        order: int = 3,
        nodes: int = 16,
        segment_m: float = 0.01,
        r_max_m: float = 0.01,
        tolerance_J_kg: float = 1e-21,
    ) -> FieldMap:
        """Tabulate U0^(2n), n = 0..order, from the exact element sum.

        A Chebyshev term is kept while its contribution to U at ``r_max_m`` exceeds
        ``tolerance_J_kg`` (1e-21 J/kg is ~1e-12 rad of phase over 2T = 0.5 s).
        """
        n_seg = max(1, int(np.ceil((z_max_m - z_min_m) / segment_m)))
        u = np.cos(np.pi * (np.arange(nodes) + 0.5) / nodes)
        centers = z_min_m + segment_m * (np.arange(n_seg) + 0.5)
        z = centers[:, None] + 0.5 * segment_m * u[None, :]
        orders = tuple(2 * n for n in range(order + 1))
        derivs = field.axis_derivatives(z, orders)
        coefs = []
        for n, k in enumerate(orders):
            c = _chebyshev_coefficients(derivs[k])
            weight = r_max_m ** (2 * n) / (4.0**n * factorial(n) ** 2)
            keep = np.flatnonzero((weight * np.abs(c) > tolerance_J_kg).any(axis=0))
            n_terms = int(keep.max()) + 1 if keep.size else 1
            coefs.append(np.ascontiguousarray(c[:, :n_terms]))
        return cls(z_min_m, segment_m, tuple(coefs), field.G_m3_kg_s2)

    @property
    def z_max_m(self) -> float:
        return self.z_min_m + self.segment_m * self.coefficients[0].shape[0]

    @property
    def order(self) -> int:
        return len(self.coefficients) - 1

    def _locate(self, z: Array) -> tuple[NDArray[np.intp], Array]:
        n_seg = self.coefficients[0].shape[0]
        t = (z - self.z_min_m) / self.segment_m
        if z.size and (t.min() < -1e-9 or t.max() > n_seg + 1e-9):
            raise ValueError(
                f"field map covers z in [{self.z_min_m:.4f}, {self.z_max_m:.4f}] m; "
                f"got z in [{z.min():.4f}, {z.max():.4f}] m"
            )
        seg = np.clip(np.floor(t).astype(np.intp), 0, n_seg - 1)
        return seg, 2.0 * (t - seg) - 1.0

    def axis_derivative(self, z_m: Array, n: int) -> Array:
        """U0^(2n)(z) in J/kg/m^(2n)."""
        z = np.asarray(z_m, float).ravel()
        seg, u = self._locate(z)
        return _clenshaw(self.coefficients[n][seg], u).reshape(np.shape(z_m))

    def potential(self, x_m: Array, y_m: Array, z_m: Array) -> Array:
        """U(r, z) from the Laplace series, J/kg."""
        z = np.asarray(z_m, float).ravel()
        r2 = np.asarray(x_m, float) ** 2 + np.asarray(y_m, float) ** 2
        r2 = np.broadcast_to(r2, np.shape(z_m)).ravel()
        seg, u = self._locate(z)
        total = np.zeros_like(z)
        r2n = np.ones_like(z)
        for n, coef in enumerate(self.coefficients):
            a_n = (-1.0) ** n / (4.0**n * factorial(n) ** 2)
            total += a_n * r2n * _clenshaw(coef[seg], u)
            r2n = r2n * r2
        return total.reshape(np.shape(z_m))
