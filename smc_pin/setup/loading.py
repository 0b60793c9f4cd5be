"""Reading a config: YAML parsed, ``--set`` overrides applied, the schema validated, with errors
that name the key (and the allowed keys, or the close match).

Loading has two stages. :func:`parse_config` checks a mapping against the schema alone (types,
signs, unknown keys). Building (:mod:`smc_pin.setup.build`) then loads the robot and checks what
depends on it: lengths against the number of joints n, the payload frame, n_p ≤ n."""

from __future__ import annotations

import copy
import re
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ValidationError

from smc_pin.errors import ConfigError
from smc_pin.setup.schema import Config, SignalText
from smc_pin.setup.schema_faults import FAULT_CONFIG_KINDS
from smc_pin.sim.signals import Signal


# -- loading ---------------------------------------------------------------------------------------
def _format_validation_error(exc: ValidationError, source: str) -> str:
    lines = [f"{source}: invalid configuration"]
    for err in exc.errors():
        loc = _format_loc(err["loc"])
        kind = err["type"]
        if kind == "extra_forbidden":
            lines.append(f"  - {loc}: unknown key{_allowed_keys(err['loc'])}")
        elif kind == "missing":
            lines.append(f"  - {loc}: required key is missing")
        else:
            got = err.get("input")
            shown = repr(got) if not isinstance(got, (dict, list)) or len(repr(got)) < 60 else "..."
            msg = str(err["msg"]).removeprefix("Value error, ")
            lines.append(f"  - {loc}: {msg} (got {shown})")
    return "\n".join(_dedupe(lines))


_UNION_TAGS = {"float", "str", "int", "bool", "list", "none", "dict"}


def _format_loc(loc: tuple[Any, ...]) -> str:
    """``('controller', 'lambda_', 'list[float]', 1)`` -> ``controller.lambda[1]``."""
    out = ""
    after_index = False
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
            after_index = True
            continue
        text = str(part)
        if after_index and text in FAULT_CONFIG_KINDS:  # a discriminated union's tag
            after_index = False
            continue
        after_index = False
        if text in _UNION_TAGS or "[" in text or "-" in text or text.startswith("function-"):
            continue
        text = "lambda" if text == "lambda_" else text
        out += f".{text}" if out else text
    return out


def _dedupe(lines: list[str]) -> list[str]:
    seen: set[str] = set()
    out = []
    for line in lines:
        key = line.split(":")[0]
        if key in seen and "unknown key" not in line:
            continue
        seen.add(key)
        out.append(line)
    return out


def _allowed_keys(loc: tuple[Any, ...]) -> str:
    model: type[BaseModel] = Config
    for part in loc[:-1]:
        field = model.model_fields.get(str(part))
        if field is None or not isinstance(field.annotation, type):
            return ""
        if not issubclass(field.annotation, BaseModel):
            return ""
        model = field.annotation
    names = [f.alias or n for n, f in model.model_fields.items()]
    return f" (allowed: {', '.join(names)})"


def _signal_errors(cfg: Config) -> None:
    """Parse every signal now, so an unparsable one is reported with its key and column."""
    items: list[tuple[str, SignalText]] = [("plant.payload_mass", cfg.plant.payload_mass)]
    items += [(f"plant.disturbance[{i}]", s) for i, s in enumerate(cfg.plant.disturbance)]
    references = [
        (f"reference.q[{i}]", s)
        for i, s in enumerate(cfg.reference.q or [] if cfg.reference is not None else [])
    ]
    for key, value in items + references:
        try:
            signal = Signal(value)
            if key.startswith("reference"):
                signal.derivative(2)  # a reference needs its velocity and acceleration
        except ConfigError as exc:
            raise ConfigError(f"{key}: {exc}") from None


def parse_config(data: Any, source: str = "config") -> Config:
    """Validate a mapping (e.g. parsed YAML) into a :class:`Config`."""
    if not isinstance(data, dict):
        raise ConfigError(
            f"{source}: the top level must be a mapping of sections, got {type(data).__name__}"
        )
    try:
        cfg = Config.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(_format_validation_error(exc, source)) from None
    _signal_errors(cfg)
    return cfg


def read_yaml(path: Path) -> Any:
    """Read a YAML file; errors name the file, line and column."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"config file not found: {path}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read config file {path}: {exc}") from None
    try:
        return yaml.safe_load(text)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise ConfigError(f"{path}: YAML syntax error{where}: {exc.problem}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: YAML error: {exc}") from None


_INDEXED = re.compile(r"^(?P<name>[^\[\]]+)(?P<index>(?:\[-?\d+\])*)$")


def apply_overrides(data: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """Apply ``dotted.key=VALUE`` overrides (VALUE parsed as YAML) to a copy of ``data``.

    A part may index a list: ``reference.waypoints.q[1]=[0, 0.5]``, ``observer.gamma1[0]=20``
    (the list must exist, in the file or in an earlier override)."""
    out = copy.deepcopy(data)
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"--set {item!r}: expected KEY=VALUE, e.g. model.error=0")
        key, raw = item.split("=", 1)
        parts = [p for p in key.strip().split(".") if p]
        if not parts:
            raise ConfigError(f"--set {item!r}: empty key")
        try:
            value = yaml.safe_load(raw)
        except yaml.YAMLError as exc:
            raise ConfigError(f"--set {item!r}: VALUE is not valid YAML ({exc})") from None
        steps: list[str | int] = []
        for p in parts:
            m = _INDEXED.match(p)
            if m is None:
                raise ConfigError(f"--set {item!r}: {p!r} is not a key or key[index]")
            steps.append(m.group("name"))
            steps += [int(i) for i in re.findall(r"-?\d+", m.group("index"))]
        node: Any = out
        path = ""
        for here, nxt in zip(steps[:-1], steps[1:], strict=True):
            path += f"[{here}]" if isinstance(here, int) else f".{here}" if path else here
            node = _descend(node, here, isinstance(nxt, int), item, path)
        last = steps[-1]
        if isinstance(last, int):
            _check_index(node, last, item)
        elif not isinstance(node, dict):
            raise ConfigError(f"--set {item!r}: {last!r} is set inside a list, not a section")
        node[last] = value
    return out


def _check_index(node: Any, index: int, item: str) -> None:
    if not isinstance(node, list):
        raise ConfigError(f"--set {item!r}: [{index}] indexes something that is not a list")
    if not -len(node) <= index < len(node):
        raise ConfigError(
            f"--set {item!r}: index {index} is out of range (the list has {len(node)} items; "
            "set the whole list to change its length)"
        )


def _descend(node: Any, step: str | int, list_next: bool, item: str, path: str) -> Any:
    if isinstance(step, int):
        _check_index(node, step, item)
        return node[step]
    if not isinstance(node, dict):
        raise ConfigError(f"--set {item!r}: {step!r} is looked up inside a list")
    if list_next:
        if not isinstance(node.get(step), list):
            raise ConfigError(
                f"--set {item!r}: {step!r} is not a list here (give it whole first: "
                f"--set {path}=[...])"
            )
        return node[step]
    if not isinstance(node.get(step, {}), dict):
        raise ConfigError(f"--set {item!r}: {step!r} is not a section")
    return node.setdefault(step, {})


def load_config(path: str | Path, overrides: list[str] | None = None) -> tuple[Config, Path]:
    """Read, override and validate a config file; returns it and the folder it resolves from."""
    path = Path(path)
    data = read_yaml(path)
    if data is None:
        raise ConfigError(f"{path}: the file is empty")
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: the top level must be a mapping of sections")
    data = apply_overrides(data, overrides or [])
    return parse_config(data, str(path)), path.resolve().parent
