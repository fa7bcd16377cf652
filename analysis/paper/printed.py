"""The paper's printed numbers (Jain, Tino, Cacciapuoti, Rosi), as data, in its own units.

One place for every figure the paper-comparison page sets beside ours, and for the parameters
of Tables 2 and 3. Nothing here is computed; units are in the names.
Source: ../shared/paper/000_fc0f0bd9c74b88ee.txt (table numbers as printed).
"""

from __future__ import annotations

WIDTHS = ("sigma_r", "sigma_z", "sigma_vr", "sigma_vz")
# Tables 2 (configuration I: Cartesian offsets) and 3 (configuration II, also the rows of
# Table 7: radial offsets): which cloud parameters each varies, in the printed order. Their
# grids are columns of the one table of cloud parameters (gctl.config.cloud_parameters).
TABLE2_PARAMETERS = ("x", "y", "z_dw", "z_up", "v_x", "v_y", "v_z", *WIDTHS)
TABLE3_PARAMETERS = ("r", "z_dw", "z_up", "v_r", "v_z", *WIDTHS)

# Table 1: optimized single-particle parameters (source-mass frame).
TABLE1: dict[str, dict[str, float]] = {
    "config1": {"z0_m": -0.1617, "T_s": 0.220, "d_m": 0.230, "v0_m_s": 2.167},
    "config2": {"z0_m": -0.2322, "T_s": 0.263, "d_m": 0.329, "v0_m_s": 2.593},
}
# "Numerical simulations": homogeneous-gradient region, d ~ g T^2 / 2 ~ L / 2 (homogeneity
# criterion: gradiometer_optimize.GRADIENT_HOMOGENEITY_REL).
REGION_LENGTH_CONFIG1_M = 0.5  # "a region of ~0.5 m ... homogeneous better than 2 %"

# Table 4 (coil frame, origin at the bias-coil centre).
TABLE4: dict[str, float] = {
    "bias_length_m": 4.0,
    "short_length_m": 0.230,
    "turns_per_m": 1000.0,
    "bias_current_a": 9.9e-3,
    "short_current_a": 19e-3,
    "pulse_duration_s": 4e-3,
    "z_b_m": -1.373,
    "z0_m": -1.850,
}

# Tables 5 and 6: max-to-min of Phi_r in 1e-6 G at 0.1, 0.5, 1 % compensation offsets.
COMPENSATION_OFFSETS_REL = (0.001, 0.005, 0.01)
TABLE5_PPM: dict[str, tuple[float, float, float]] = {
    "x": (5, 5, 5),
    "y": (4, 4, 4),
    "z_dw": (6, 7, 8),
    "z_up": (21, 22, 23),
    "v_x": (5, 5, 5),
    "v_y": (3, 3, 3),
    "v_z": (4, 4, 4),
    "sigma_r": (16, 17, 18),
    "sigma_z": (12, 12, 12),
    "sigma_vr": (59, 59, 59),
    "sigma_vz": (8, 8, 8),
}
TABLE6_PPM: dict[str, tuple[float, float, float]] = {
    "r": (3, 3, 3),
    "z_dw": (6, 7, 8),
    "z_up": (5, 6, 7),
    "v_r": (1.4, 1.6, 1.8),
    "v_z": (1.0, 1.1, 1.3),
    "sigma_r": (3, 3, 3),
    "sigma_z": (3, 3, 3),
    "sigma_vr": (20, 20, 20),
    "sigma_vz": (1.3, 1.7, 2),
}
# Table 7: max-to-min of Phi_B in 1e-6 G, configuration I.
TABLE7_PPM: dict[str, float] = {
    "r": 36,
    "z_dw": 69,
    "z_up": 65,
    "v_r": 57,
    "v_z": 99,
    "sigma_r": 36,
    "sigma_z": 111,
    "sigma_vr": 63,
    "sigma_vz": 21,
}

# Captions and "Results": simulation standard errors and the sigma_vr finding.
STANDARD_ERROR_RAD = {"config1": 3e-6, "config2": 1.5e-6}  # Tables 5 and 6 captions
STANDARD_ERROR_PPM = {"config1": 2.0, "config2": 1.0}
PHI_B_STANDARD_ERROR_RAD = 45e-6  # Table 7 caption (= 31e-6 G)
PHI_B_STANDARD_ERROR_PPM = 31.0
RESOLUTION_RAD_AT_1000 = (2e-6, 3e-6)  # "1000 atoms per cloud ... 2 - 3 urad"
SIGMA_VR_SLOPE_URAD_PER_MM_S = {"config1": 7.0, "config2": 2.6}
SIGMA_VR_ERROR_MM_S = 3.0  # "Assuming a 3 mm/s error on sigma_vr"
SIGMA_VR_G_ERROR_PPM = {"config1": 13.0, "config2": 5.0}
PHI_MAGNITUDE_RAD = 1.5  # "3 urad ~ 2e-6 G" and "1.5 urad ~ 1e-6 G"
MULTIPOLE_ACCURACY_RAD = 1e-6  # 3-term multipole "< 1 urad with respect to the exact formula"

# Parameters the paper calls out: everything but sigma_vr shows "no clear dependence".
TREND_PARAMETERS = ("sigma_vr",)
