"""A resumable columnar result set: a directory of Parquet fragments, one per finished task.

Layout of ``DIR`` (conventionally named ``*.parquet``): ``_manifest.json`` (what is computed:
a restart must match it), and ``part-NNNNNN.parquet`` per task id, each written to a hidden
temporary file and renamed, so a killed writer leaves either a whole fragment or none. Readers
see one table: ``pyarrow.parquet.read_table(DIR)`` (files starting with ``_`` or ``.`` are
ignored).
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from gctl.errors import UserError

MANIFEST = "_manifest.json"
_PART = re.compile(r"^part-(\d{6})\.parquet$")


class ManifestMismatchError(UserError, ValueError):
    """The directory holds fragments of a different computation."""


class FragmentStore:
    """Fragments of one computation described by ``manifest`` (JSON-able) in ``root``."""

    def __init__(self, root: Path, manifest: Mapping[str, Any]) -> None:
        self.root = root
        self.manifest = json.loads(json.dumps(manifest))  # as it reads back
        path = root / MANIFEST
        if path.exists():
            if json.loads(path.read_text(encoding="utf-8")) != self.manifest:
                raise ManifestMismatchError(
                    f"{root} holds the results of another computation ({MANIFEST} differs): "
                    "use another output or delete it"
                )
        else:
            root.mkdir(parents=True, exist_ok=True)
            self._write_atomic(path, json.dumps(self.manifest, indent=1).encode())

    def done(self) -> set[int]:
        """Ids of the tasks whose fragment is written."""
        return {int(m.group(1)) for p in self.root.iterdir() if (m := _PART.match(p.name))}

    def write(self, task_id: int, columns: Mapping[str, Any]) -> Path:
        """The fragment of ``task_id`` from equal-length columns (lists or numpy arrays)."""
        path = self.root / f"part-{task_id:06d}.parquet"
        sink = pa.BufferOutputStream()
        pq.write_table(pa.table(dict(columns)), sink)
        self._write_atomic(path, sink.getvalue().to_pybytes())
        return path

    def read(self) -> pa.Table:
        """Every fragment as one table."""
        return pq.read_table(self.root)

    def _write_atomic(self, path: Path, data: bytes) -> None:
        tmp = path.with_name(f".{path.name}.tmp")
        with tmp.open("wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
