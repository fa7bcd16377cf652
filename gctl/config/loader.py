"""Load apparatus configs: presets or TOML files, ``--set a.b=value`` overrides, clear errors."""

from __future__ import annotations

import tomllib
from collections.abc import Iterable, Mapping
from importlib import resources
from pathlib import Path
from typing import Any, TypeVar, get_args

import tomli_w
from pydantic import BaseModel, ValidationError

from gctl.config.schema import ApparatusConfig
from gctl.errors import UserError

M = TypeVar("M", bound=BaseModel)


class ConfigError(UserError, ValueError):
    """A configuration problem, with a message that names the field and the allowed range."""


def preset_names() -> list[str]:
    """Names of the shipped presets (files in gctl/config/presets)."""
    files = resources.files("gctl.config").joinpath("presets").iterdir()
    return sorted(p.name.removesuffix(".toml") for p in files if p.name.endswith(".toml"))


def read_toml(path: Path | str) -> dict[str, Any]:
    """Parse a TOML file; errors name the file and the position."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"cannot read config file {path}: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        byte = exc.object[exc.start]
        raise ConfigError(f"{path} is not UTF-8 text (byte {byte:#04x} at {exc.start})") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None


def preset_data(name: str) -> dict[str, Any]:
    """The raw TOML table of a preset."""
    if name not in preset_names():
        raise ConfigError(f"unknown preset {name!r}; available: {', '.join(preset_names())}")
    text = resources.files("gctl.config").joinpath(f"presets/{name}.toml").read_text("utf-8")
    return tomllib.loads(text)


def parse_override(item: str) -> tuple[list[str], Any]:
    """Split ``a.b.c=value``; the value is read as a TOML value, else as a bare string."""
    if "=" not in item:
        raise ConfigError(f"--set {item!r}: expected dotted.key=value")
    key, raw = item.split("=", 1)
    path = [p for p in key.strip().split(".") if p]
    if not path:
        raise ConfigError(f"--set {item!r}: empty key")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return path, value


def apply_overrides(data: dict[str, Any], overrides: Iterable[str]) -> dict[str, Any]:
    """Return a copy of ``data`` with each ``dotted.key=value`` set (list items by index)."""
    import copy

    out = copy.deepcopy(data)
    for item in overrides:
        path, value = parse_override(item)
        node: Any = out
        for i, part in enumerate(path[:-1]):
            node = _child(node, part, path[: i + 1], item)
        last = path[-1]
        if isinstance(node, list):
            node[_index(node, last, item)] = value
        else:
            node[last] = value
    return out


def _index(node: list[Any], part: str, item: str) -> int:
    if not part.isdigit() or int(part) >= len(node):
        raise ConfigError(f"--set {item!r}: {part!r} is not an index below {len(node)}")
    return int(part)


def _child(node: Any, part: str, where: list[str], item: str) -> Any:
    if isinstance(node, list):
        return node[_index(node, part, item)]
    if not isinstance(node, dict):
        raise ConfigError(f"--set {item!r}: {'.'.join(where[:-1])} is not a table")
    return node.setdefault(part, {})


def _field_info(model: type[BaseModel], loc: tuple[Any, ...]) -> Any:
    """The FieldInfo at ``loc`` (list indices skipped), or None."""
    info = None
    current: Any = model
    for part in loc:
        if isinstance(part, int):
            continue
        fields = getattr(current, "model_fields", None)
        if not fields or part not in fields:
            return None
        info = fields[part]
        ann = info.annotation
        for arg in (*get_args(ann), ann):
            for inner in (*get_args(arg), arg):
                if isinstance(inner, type) and issubclass(inner, BaseModel):
                    current = inner
    return info


def allowed_range(model: type[BaseModel], loc: tuple[Any, ...]) -> str:
    """'allowed: 0.001 < x <= 2' from the field's numeric constraints, or ''."""
    info = _field_info(model, loc)
    if info is None:
        return ""
    lo = hi = ""
    for m in info.metadata:
        for attr, sym, side in (
            ("gt", "<", "lo"),
            ("ge", "<=", "lo"),
            ("lt", "<", "hi"),
            ("le", "<=", "hi"),
        ):
            bound = getattr(m, attr, None)
            if bound is not None:
                if side == "lo":
                    lo = f"{bound} {sym} "
                else:
                    hi = f" {sym} {bound}"
    if not (lo or hi):
        return ""
    return f" (allowed: {lo}{loc[-1]}{hi})"


def format_validation_error(exc: ValidationError, model: type[BaseModel] | None = None) -> str:
    """One line per problem: ``field.path = value: message (allowed: range)``."""
    lines = []
    for err in exc.errors():
        loc = ".".join(str(p) for p in err["loc"]) or "(top level)"
        msg = err["msg"]
        if err["type"] == "extra_forbidden":
            lines.append(f"{loc}: unknown field")
            continue
        if err["type"] == "missing":
            lines.append(f"{loc}: required field is missing")
            continue
        value = err.get("input")
        shown = "" if isinstance(value, dict | list) else f" = {value!r}"
        bounds = allowed_range(model, tuple(err["loc"])) if model is not None else ""
        lines.append(f"{loc}{shown}: {msg}{bounds}")
    return "; ".join(lines)


def validate(model: type[M], data: Mapping[str, Any], what: str = "config") -> M:
    """Validate ``data`` against ``model``; raise ConfigError naming each bad field."""
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(f"invalid {what}: {format_validation_error(exc, model)}") from None


def load_apparatus(
    preset: str | None = None,
    config_file: Path | str | None = None,
    overrides: Iterable[str] = (),
) -> ApparatusConfig:
    """Resolve an apparatus config: a preset or a file (default preset ``config1``), then
    ``--set`` overrides, then validation."""
    if preset is not None and config_file is not None:
        raise ConfigError("give either --preset or --config, not both")
    data = read_toml(config_file) if config_file is not None else preset_data(preset or "config1")
    return validate(ApparatusConfig, apply_overrides(data, overrides), "apparatus config")


def to_toml(model: BaseModel) -> str:
    """The resolved model as TOML (fields left at None are omitted)."""
    return tomli_w.dumps(model.model_dump(mode="json", exclude_none=True))
