"""MkDocs hook: the configuration and CLI references, generated from the schema and the parser.

A page holding ``<!-- smc-pin:config-reference -->`` gets one table per config section (every key
with its type, default, unit and meaning); ``<!-- smc-pin:cli-reference -->`` gets each command's
``--help``. The meanings are the schema's own: a field's ``description``, else the ``#:`` comment
above it or the comment after it in ``smc_pin/setup/schema.py``.
"""

from __future__ import annotations

import argparse
import inspect
import re
import tokenize
from io import StringIO
from typing import Any

from pydantic import BaseModel
from pydantic_core import PydanticUndefined

UNITS = (
    "kg·m²/kg", "kg·m²", "kg", "N·m·s/rad", "N·m", "N", "rad/s²", "rad/s", "rad", "Hz", "1/s", "s",
    "m",
)  # fmt: skip


def _comments(cls: type[BaseModel]) -> dict[str, str]:
    """``field -> comment`` from the class's source: ``#:`` lines above a field, or the comment
    after it on its line."""
    source = inspect.getsource(cls)
    out: dict[str, str] = {}
    above: list[str] = []
    tokens = list(tokenize.generate_tokens(StringIO(source).readline))
    lines = source.splitlines()
    for i, line in enumerate(lines):
        stripped = line.strip()
        if stripped.startswith("#:") or (stripped.startswith("#") and above):
            above.append(stripped.lstrip("#:").strip())
            continue
        m = re.match(r"\s+(\w+)\s*:", line)
        if m and not stripped.startswith(("def ", "@", '"')):
            name = m.group(1)
            trailing = [
                t.string[1:].strip()
                for t in tokens
                if t.type == tokenize.COMMENT
                and t.start[0] == i + 1
                and not t.string.startswith("# type:")
                and "fmt:" not in t.string
            ]
            text = " ".join(above) or " ".join(trailing)
            if text:
                out[name] = text
        above = []
    return out


def _type_name(annotation: Any) -> str:
    """A readable type: validators and ``Annotated`` metadata dropped, ``Optional`` spelled out."""
    text = str(annotation).replace("typing.", "").replace("NoneType", "None")
    validator = r", (AfterValidator|BeforeValidator|FieldInfo)\([^()]*(\([^()]*\)[^()]*)*\)"
    text = re.sub(validator, "", text)
    text = re.sub(r"<class '(\w+)'>", r"\1", text)
    text = re.sub(r"smc_pin(\.\w+)+\.(\w+Config)\b", r"\2", text)  # a section by its name
    text = re.sub(r"Annotated\[(.*)\]$", r"\1", text)
    m = re.fullmatch(r"Optional\[(.*)\]", text)
    if m:
        text = f"{m.group(1)} | None"
    return text.replace("float | list[float]", "number or list")


def _section_type(annotation: Any) -> type[BaseModel] | None:
    """The section model of a field (``X`` or ``X | None``), or None for a plain key."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    if getattr(annotation, "__origin__", None) is list:
        return None
    for arg in getattr(annotation, "__args__", ()):
        if isinstance(arg, type) and issubclass(arg, BaseModel):
            return arg
    return None


def _item_types(annotation: Any) -> list[type[BaseModel]]:
    """The models a list field's items can be (a discriminated union's members)."""
    if getattr(annotation, "__origin__", None) is not list:
        return []
    found: list[type[BaseModel]] = []

    def walk(a: Any) -> None:
        if isinstance(a, type) and issubclass(a, BaseModel):
            found.append(a)
        for arg in getattr(a, "__args__", ()):
            walk(arg)
        for meta in getattr(a, "__metadata__", ()):
            walk(meta)

    walk(annotation)
    return found


def _split_unit(text: str) -> tuple[str, str]:
    for unit in UNITS:
        if text == unit:
            return unit, ""
        for sep in (", ", " of ", " per ", "; ", " ("):
            if text.startswith(unit + sep):
                rest = text[len(unit) + len(sep) :] if sep != " (" else text[len(unit) + 1 :]
                return unit, (rest[0].upper() + rest[1:]) if rest else ""
    return "", text


def _default(field: Any) -> str:
    if field.default_factory is not None:
        try:
            value = field.default_factory()
        except TypeError:
            return ""
        if isinstance(value, BaseModel):
            return "(section)"
        return f"`{value!r}`"
    if field.default is PydanticUndefined:
        return "**required**"
    return f"`{field.default!r}`"


def config_reference() -> str:
    from smc_pin.setup.schema import Config

    out: list[str] = []

    def section(model: type[BaseModel], prefix: str) -> None:
        comments = _comments(model)
        rows, subsections = [], []
        for name, field in model.model_fields.items():
            key = field.alias or name
            ann = field.annotation
            sub = _section_type(ann)
            if sub is not None:
                subsections.append((sub, f"{prefix}.{key}" if prefix else key))
                continue
            for item in _item_types(ann):
                kind = item.model_fields.get("kind")
                if kind is not None:
                    tag = str(kind.annotation).split("'")[1]
                    subsections.append((item, f"{prefix}.{key}[] (kind: {tag})"))
                else:
                    subsections.append((item, f"{prefix}.{key}[]"))
            extra = field.json_schema_extra if isinstance(field.json_schema_extra, dict) else {}
            meaning = " ".join((field.description or comments.get(name, "")).split())
            unit, meaning = _split_unit(meaning)
            meaning = meaning.replace("|", "\\|")
            type_text = _type_name(ann)
            if "enum" in extra:
                type_text = " \\| ".join(f"`{v}`" for v in extra["enum"])  # type: ignore[union-attr]
            elif type_text.startswith("Literal["):
                values = re.findall(r"'([^']*)'", type_text)
                type_text = " \\| ".join(f"`{v}`" for v in values)
            else:
                type_text = f"`{type_text}`".replace("|", "\\|")
            rows.append(f"| `{key}` | {type_text} | {_default(field)} | {unit} | {meaning} |")
        if rows:
            doc = inspect.getdoc(model) or ""
            if doc.startswith("Base class") or "pydantic" in doc.lower():
                doc = ""
            out.append(f"## `{prefix}`\n" if prefix else "## top level\n")
            if doc:
                out.append(doc + "\n")
            out.append("| key | type | default | unit | meaning |\n|---|---|---|---|---|")
            out.extend(rows)
            out.append("")
        for sub, sub_prefix in subsections:
            section(sub, sub_prefix)

    for name, field in Config.model_fields.items():
        sub = _section_type(field.annotation)  # (a section may be optional: reference)
        assert sub is not None, name
        section(sub, field.alias or name)
    return "\n".join(out)


def cli_reference() -> str:
    from smc_pin.apps.cli import build_parser

    parser = build_parser()
    parser.prog = "smc-pin"
    out = ["## `smc-pin`\n", "```text", parser.format_help().rstrip(), "```\n"]
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                sub.prog = f"smc-pin {name}"
                out += [f"## `smc-pin {name}`\n", "```text", sub.format_help().rstrip(), "```\n"]
    return "\n".join(out)


def on_page_markdown(markdown: str, **_: Any) -> str:
    if "<!-- smc-pin:config-reference -->" in markdown:
        markdown = markdown.replace("<!-- smc-pin:config-reference -->", config_reference())
    if "<!-- smc-pin:cli-reference -->" in markdown:
        markdown = markdown.replace("<!-- smc-pin:cli-reference -->", cli_reference())
    return markdown
