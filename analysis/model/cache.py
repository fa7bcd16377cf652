"""One owner for the apparatus models of a computation: ``ModelCache``.

An ApparatusModel is costly to build (its field maps: seconds without the on-disk cache,
fieldmap_cache.py) and cheap to reuse, so whoever runs a computation (a CLI command, the
campaign analysis, the live analysis) creates one ModelCache and passes it to what needs models:
``ModelCache.model(cfg)`` builds one model per distinct config (its JSON form is the key) and
keeps the ``size`` most recently used. Beside the models it keeps ``results``, a memo of values
derived from them (pure functions of their keys, e.g. the sensitivity study's cloud phases).

Executor workers. A job that carries a ModelCache to another process carries a handle (the
cache's id), and every process unpickles it as its own replica of that cache: a worker builds
each model once for all the jobs of one cache, and jobs run inline use the owner's cache
itself. A process keeps the replicas of at most REPLICAS_PER_PROCESS caches (a long-lived lab
cluster serves many runs), the least recently shipped dropped first.

Thread-safe: a model is built under the cache's lock (two threads wait for one build).
"""

from __future__ import annotations

import threading
import uuid
from collections import OrderedDict
from collections.abc import Callable, Hashable
from typing import Generic, TypeVar

from analysis.model.apparatus import ApparatusModel
from gctl.config.schema import ApparatusConfig

K = TypeVar("K", bound=Hashable)
V = TypeVar("V")
MODELS = 4
RESULTS = 256  # sensitivity cloud phases: ~25 kB each at 1000 atoms
REPLICAS_PER_PROCESS = 2


class Lru(Generic[K, V]):
    """A thread-safe map of at most ``size`` entries; the least recently used goes first."""

    def __init__(self, size: int) -> None:
        if size < 1:
            raise ValueError(f"size must be >= 1 (got {size})")
        self.size = size
        self._items: OrderedDict[K, V] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key: K) -> V | None:
        """The value of ``key`` (now the most recently used), or None."""
        with self._lock:
            value = self._items.get(key)
            if value is not None:
                self._items.move_to_end(key)
            return value

    def put(self, key: K, value: V) -> V:
        """Keep ``value`` as the most recently used; returns it."""
        with self._lock:
            self._items[key] = value
            self._items.move_to_end(key)
            while len(self._items) > self.size:
                self._items.popitem(last=False)
        return value

    def keys(self) -> list[K]:
        """The keys, least recently used first."""
        with self._lock:
            return list(self._items)

    def __len__(self) -> int:
        return len(self._items)


class ModelCache:
    """Apparatus models by config (at most ``size``) and a memo of ``results`` derived from
    them (at most ``results_size``)."""

    def __init__(
        self, size: int = MODELS, results_size: int = RESULTS, cache_id: str | None = None
    ) -> None:
        self.id = cache_id or uuid.uuid4().hex  # replicas in other processes share it
        self.models: Lru[str, ApparatusModel] = Lru(size)
        self.results: Lru[Hashable, object] = Lru(results_size)
        self._lock = threading.Lock()

    def model(self, cfg: ApparatusConfig) -> ApparatusModel:
        """The model of ``cfg``, built on first use."""
        return self._model(cfg.model_dump_json(), lambda: ApparatusModel(cfg))

    def model_from_json(self, config_json: str) -> ApparatusModel:
        """The model of a config given as ``ApparatusConfig.model_dump_json()`` (how jobs carry
        their config), built on first use."""
        return self._model(
            config_json,
            lambda: ApparatusModel(ApparatusConfig.model_validate_json(config_json)),
        )

    def add(self, model: ApparatusModel) -> str:
        """Keep an already built ``model``; returns its key (its config's JSON)."""
        key = model.cfg.model_dump_json()
        self.models.put(key, model)
        return key

    def _model(self, key: str, build: Callable[[], ApparatusModel]) -> ApparatusModel:
        with self._lock:
            model = self.models.get(key)
            return model if model is not None else self.models.put(key, build())

    def __reduce__(self) -> tuple[Callable[[str, int, int], ModelCache], tuple[str, int, int]]:
        """Pickled as a handle: unpickled, this process's replica of the cache."""
        return _replica, (self.id, self.models.size, self.results.size)


_replicas: Lru[str, ModelCache] = Lru(REPLICAS_PER_PROCESS)
_replicas_lock = threading.Lock()


def _replica(cache_id: str, size: int, results_size: int) -> ModelCache:
    """This process's replica of the cache ``cache_id`` (made on first use)."""
    with _replicas_lock:
        replica = _replicas.get(cache_id)
        if replica is None:
            replica = _replicas.put(cache_id, ModelCache(size, results_size, cache_id))
        return replica
