"""ModelCache: one model per distinct config per cache, kept by its owner; a replica of it per
process for the jobs that carry it there."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from analysis.model import cache as cache_module
from analysis.model.apparatus import ApparatusModel
from analysis.model.cache import Lru, ModelCache
from analysis.model.montecarlo import Parameter
from analysis.model.sensitivity import sensitivity_study
from gctl.config import ApparatusConfig
from gctl.config.cloud_parameters import cloud_parameter
from gctl.config.montecarlo import MonteCarloSettings


def test_one_model_per_config_least_recently_used_dropped(cfg1: ApparatusConfig) -> None:
    models = ModelCache(size=2)
    a = models.model(cfg1)
    assert models.model(cfg1) is a
    assert models.model_from_json(cfg1.model_dump_json()) is a
    other = [cfg1.model_copy(update={"name": f"copy {k}"}) for k in range(2)]
    b = models.model(other[0])
    assert models.model(cfg1) is a  # now the most recently used
    models.model(other[1])  # drops other[0]
    assert models.model(cfg1) is a and models.model(other[0]) is not b
    assert len(models.models) == 2


def test_a_built_model_is_shared(cfg2: ApparatusConfig) -> None:
    models = ModelCache()
    model = ApparatusModel(cfg2)
    key = models.add(model)
    assert key == cfg2.model_dump_json() and models.model(cfg2) is model


def test_lru_keeps_the_most_recent() -> None:
    lru: Lru[str, int] = Lru(2)
    lru.put("a", 1), lru.put("b", 2)
    assert lru.get("a") == 1  # b is now the oldest
    lru.put("c", 3)
    assert lru.keys() == ["a", "c"] and lru.get("b") is None
    with pytest.raises(ValueError, match="size must be >= 1"):
        Lru(0)


def test_a_pickled_cache_is_this_processs_replica(cfg1: ApparatusConfig) -> None:
    """What a worker sees: one replica per cache (same id, its own models), the same for
    every job of that cache; replicas of at most REPLICAS_PER_PROCESS caches are kept."""
    owner = ModelCache(size=3)
    owner.model(cfg1)
    first = pickle.loads(pickle.dumps(owner))
    assert first is not owner and first.id == owner.id and len(first.models) == 0
    assert first.models.size == 3
    assert pickle.loads(pickle.dumps(owner)) is first
    for _ in range(cache_module.REPLICAS_PER_PROCESS):
        pickle.loads(pickle.dumps(ModelCache()))
    assert pickle.loads(pickle.dumps(owner)) is not first  # dropped, a fresh replica


def test_inline_study_uses_the_callers_cache(model2: ApparatusModel) -> None:
    """Jobs run in this process take the model from the caller's cache (no second build) and
    leave the cloud phases there."""
    models = ModelCache()
    param = Parameter.on_grid(cloud_parameter("z_up"))
    settings = MonteCarloSettings(n_atoms=20, n_seeds=2, offsets_rel=(0.001,))
    study = sensitivity_study(model2, [param], settings, models=models)
    assert models.models.keys() == [model2.cfg.model_dump_json()]
    assert models.model(model2.cfg) is model2
    # per repetition: the upper cloud at the five z_up values, the lower one unchanged
    assert len(models.results) == 2 * (5 + 1)
    assert np.isfinite(study.rows[0].phi_r.max_min_rad).all()  # type: ignore[union-attr]
