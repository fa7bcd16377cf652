"""Config schema and loader: presets, overrides, and errors that name the field and range."""

from __future__ import annotations

import pytest

from gctl.config import ConfigError, load_apparatus, preset_names, to_toml
from gctl.config.loader import apply_overrides, parse_override


def test_presets_load() -> None:
    assert {"config1", "config2"} <= set(preset_names())
    c1 = load_apparatus("config1")
    assert c1.interferometer.T_s == 0.220 and c1.interferometer.d_m == 0.230
    assert c1.v0_m_s == pytest.approx(2.167, abs=5e-4)  # Table 1: 2.167 m/s
    c2 = load_apparatus("config2")
    assert c2.interferometer.T_s == 0.263


def test_override_types_and_list_index() -> None:
    assert parse_override("a.b=1e-3") == (["a", "b"], 1e-3)
    assert parse_override("a=true") == (["a"], True)
    assert parse_override("a=config2") == (["a"], "config2")
    data = apply_overrides({"x": [{"y": 1}, {"y": 2}]}, ["x.1.y=5"])
    assert data == {"x": [{"y": 1}, {"y": 5}]}
    with pytest.raises(ConfigError, match="not an index"):
        apply_overrides({"x": [{"y": 1}]}, ["x.3.y=5"])


def test_errors_name_field_value_and_range() -> None:
    with pytest.raises(ConfigError) as err:
        load_apparatus("config1", overrides=["clouds.sigma_vr_m_s=-1"])
    assert "clouds.sigma_vr_m_s = -1" in str(err.value)
    assert "allowed: 0 <= sigma_vr_m_s <= 1" in str(err.value)


def test_physical_fields_refuse_nan_and_strings() -> None:
    for bad in ("nan", "inf", "'fast'"):
        with pytest.raises(ConfigError, match=r"interferometer\.T_s"):
            load_apparatus("config1", overrides=[f"interferometer.T_s={bad}"])


def test_geometry_cross_checks() -> None:
    with pytest.raises(ConfigError, match="radius_inner_m < radius_outer_m"):
        load_apparatus("config2", overrides=["source_mass.elements.0.radius_inner_m=0.6"])
    with pytest.raises(ConfigError, match="density_offsets_rel has 1 entries"):
        load_apparatus("config2", overrides=["source_mass.elements.0.density_offsets_rel=[0.0]"])


def test_to_toml_round_trip() -> None:
    import tomllib

    from gctl.config.schema import ApparatusConfig

    cfg = load_apparatus("config1")
    again = ApparatusConfig.model_validate(tomllib.loads(to_toml(cfg)))
    assert again == cfg
