"""The Earth's field in the apparatus frame: g, the gravity-gradient tensor, the rotation rate.

Apparatus frame: z along the tube axis (k_eff along +-z), x at ``azimuth_deg`` east of north
when the tube is vertical. Local frame ENU (east, north, up). The Earth turns at
Omega_E = 7.292115e-5 rad/s (IERS) about its axis: Omega = Omega_E (0, cos lat, sin lat) in ENU.
A spherical Earth's gradient is trace-free: a = Gamma x with Gamma = diag(-G_zz/2, -G_zz/2, G_zz)
(G_zz = environment.gravity_gradient_s2 > 0: g weakens upward). A tilt of the apparatus by
the small angles (theta_x, theta_y) about its own x and y axes rotates every vector
v_app = R^T v_ENU (R = R_y(theta_y) R_x(theta_x) applied to the apparatus axes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
OMEGA_EARTH_RAD_S = 7.292115e-5  # IERS Conventions (2010), nominal mean angular velocity


@dataclass(frozen=True)
class EarthField:
    """g (m/s^2, pointing down), Gamma (1/s^2, a = Gamma x) and Omega (rad/s), apparatus frame."""

    g_vec_m_s2: Array
    gradient_s2: Array
    omega_rad_s: Array


def rotation(tilt_x_rad: float, tilt_y_rad: float) -> Array:
    """Columns: the apparatus axes in a frame where the untilted apparatus axes are the basis."""
    cx, sx = math.cos(tilt_x_rad), math.sin(tilt_x_rad)
    cy, sy = math.cos(tilt_y_rad), math.sin(tilt_y_rad)
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cx, -sx], [0.0, sx, cx]])
    ry = np.array([[cy, 0.0, sy], [0.0, 1.0, 0.0], [-sy, 0.0, cy]])
    return ry @ rx


def earth_field(
    g_m_s2: float,
    gradient_zz_s2: float,
    *,
    tensor: bool,
    rotating: bool,
    latitude_deg: float,
    azimuth_deg: float,
    tilt_rad: tuple[float, float] = (0.0, 0.0),
) -> EarthField:
    """The Earth's field as seen in the (possibly tilted) apparatus frame."""
    lat, az = math.radians(latitude_deg), math.radians(azimuth_deg)
    # untilted apparatus axes in ENU: x at azimuth az, y = up x x, z up
    axes = np.array(
        [[math.sin(az), math.cos(az), 0.0], [-math.cos(az), math.sin(az), 0.0], [0.0, 0.0, 1.0]]
    ).T
    to_app = (axes @ rotation(*tilt_rad)).T  # v_app = to_app @ v_ENU
    horizontal = -0.5 * gradient_zz_s2 if tensor else 0.0
    gamma = np.diag([horizontal, horizontal, gradient_zz_s2])
    omega = OMEGA_EARTH_RAD_S * np.array([0.0, math.cos(lat), math.sin(lat)])
    return EarthField(
        g_vec_m_s2=to_app @ np.array([0.0, 0.0, -g_m_s2]),
        gradient_s2=to_app @ gamma @ to_app.T,
        omega_rad_s=to_app @ omega if rotating else np.zeros(3),
    )
