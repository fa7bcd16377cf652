"""Live reduction of the Delta nu_0 scan: ellipse phase per detuning, minus the model's Phi_B,
fitted linearly in the detuning; Delta nu_0 zeroes the fit.

Sign: the ellipse phase (upper minus lower, ``phase_sign=+1``: in [0, pi]) is gravity +
compensation + Phi_B, each from the model built with the shots' k_sign (the gravity and
compensation terms of a k_sign = -1 model already carry the flipped sign), so the residual is
phase - Phi_B for either k_sign.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from analysis.ellipse import fit_ellipse
from gctl.errors import UserError
from gctl.records import ScanFit


class FitError(UserError, RuntimeError):
    """An ellipse or a scan could not be fitted (the message says where)."""


@dataclass(frozen=True)
class Phase:
    phi_rad: float
    std_rad: float


def ellipse_phase(p_lower: ArrayLike, p_upper: ArrayLike, where: str) -> Phase:
    """Differential phase of a set of shots (direct fit, Phi in [0, pi])."""
    fit = fit_ellipse(np.asarray(p_lower), np.asarray(p_upper), method="direct", phase_sign=+1)
    if not fit.success or not np.isfinite(fit.phi_rad):
        raise FitError(f"ellipse fit failed for {where}: {fit.message}")
    std = fit.phi_std_rad if np.isfinite(fit.phi_std_rad) and fit.phi_std_rad > 0 else np.nan
    return Phase(float(fit.phi_rad), float(std))


def fit_scan(
    position: str,
    k_sign: int,
    detunings_hz: list[float],
    phases: list[Phase],
    phi_b_model_rad: float,
    model_delta_nu0_hz: float,
) -> ScanFit:
    """Weighted straight line residual(detuning); Delta nu_0 = -intercept / slope, with its std
    from the fit covariance (unit weights if the ellipse fits gave no uncertainties)."""
    x = np.asarray(detunings_hz, dtype=float)
    phi = np.array([p.phi_rad for p in phases])
    std = np.array([p.std_rad for p in phases])
    residual = phi - phi_b_model_rad
    w = 1.0 / std**2 if np.all(np.isfinite(std)) else np.ones_like(x)
    x0 = model_delta_nu0_hz  # centre the abscissa: conditioning
    design = np.stack([np.ones_like(x), x - x0], axis=1)
    cov = np.linalg.inv(design.T @ (w[:, None] * design))
    a, b = cov @ design.T @ (w * residual)
    if b == 0 or not np.isfinite(b):
        raise FitError(f"scan at {position}: residual phase does not depend on the detuning")
    dnu0 = x0 - a / b
    # d(dnu0) = -da / b + a db / b^2
    grad = np.array([-1.0 / b, a / b**2])
    var = float(grad @ cov @ grad)
    if not np.all(np.isfinite(std)):
        dof = max(len(x) - 2, 1)
        var *= float(np.sum((residual - (a + b * (x - x0))) ** 2)) / dof
    return ScanFit(
        position=position,
        k_sign=k_sign,  # type: ignore[arg-type]
        detunings_hz=x.tolist(),
        phases_rad=phi.tolist(),
        phase_std_rad=np.nan_to_num(std, nan=0.0).tolist(),
        phi_b_model_rad=phi_b_model_rad,
        slope_rad_per_hz=float(b),
        delta_nu0_hz=float(dnu0),
        delta_nu0_std_hz=float(np.sqrt(max(var, 0.0))),
        model_delta_nu0_hz=model_delta_nu0_hz,
    )
