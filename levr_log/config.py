"""Typed YAML files (retargeting parameters, embodiments): strict models, one-sentence errors.

Validation is strict — no unknown keys, no strings where numbers belong, ranges checked — and every
problem is one sentence that names the file and the key (`arm.weigths`: "did you mean 'weights'?").
A file's hash is over its *resolved* content (canonical JSON), so two files that differ only in
layout, comments or omitted defaults hash the same.
"""

from __future__ import annotations

import difflib
import hashlib
import json
import math
import re
from typing import Any

import yaml
from pydantic import BaseModel, ConfigDict, ValidationError

from levr_log.errors import UserError


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)


class _Loader(yaml.SafeLoader):
    """YAML 1.1 reads `1e-4` as a string; these files are full of such numbers. Safe: no tags."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?(?:[eE][-+]?[0-9]+)$"),
    list("-+0123456789"),
)


def load_yaml(text: str, source: str, error: type[UserError] = UserError) -> Any:
    """Parse YAML (safe loader, YAML-1.2-style floats); a syntax error is one sentence."""
    try:
        return yaml.load(text, Loader=_Loader)  # noqa: S506 — a SafeLoader subclass
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise error(f"{source}: is not valid YAML{where} ({getattr(e, 'problem', None) or e})") from None


def validate(model: type[BaseModel], data: Any, source: str, error: type[UserError] = UserError) -> Any:
    """`model` from plain data, or `error` with one sentence naming the file and the key."""
    reject_non_finite(data, source, error)
    try:
        return model.model_validate_json(json.dumps(data, default=str))
    except ValidationError as e:
        raise error(sentence(e, source, model)) from None


OMIT_NONE = {"omit_none": True}  # `Field(None, json_schema_extra=OMIT_NONE)`: see `dump`


def dump(model: BaseModel) -> dict:
    """The resolved model as plain data. A field marked OMIT_NONE is left out while it is None, so
    adding an optional feature (off by default) to a file format leaves every existing file's
    hash — and the outputs recorded under it — as they were."""
    data = model.model_dump(mode="json")
    _omit(model, data)
    return data


def _omit(model: BaseModel, data: dict) -> None:
    for name, f in type(model).model_fields.items():
        value = getattr(model, name)
        if isinstance(value, BaseModel):
            _omit(value, data[name])
        elif value is None and (f.json_schema_extra or {}).get("omit_none"):
            data.pop(name, None)


def canonical_json(model: BaseModel) -> str:
    return json.dumps(dump(model), sort_keys=True, separators=(",", ":"), allow_nan=False)


def content_hash(model: BaseModel) -> str:
    """sha256 of the canonical JSON of the resolved model."""
    return hashlib.sha256(canonical_json(model).encode()).hexdigest()


def reject_non_finite(node: Any, source: str, error: type[UserError] = UserError, loc: str = "") -> None:
    if isinstance(node, float) and not math.isfinite(node):
        raise error(f"{source}: '{loc}' must be a finite number (got {node})")
    if isinstance(node, dict):
        for k, v in node.items():
            reject_non_finite(v, source, error, f"{loc}.{k}" if loc else str(k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            reject_non_finite(v, source, error, f"{loc}[{i}]")


def sentence(e: ValidationError, source: str, model: type[BaseModel]) -> str:
    err = e.errors(include_url=False)[0]
    # Discriminated unions add the tag as a path element ("arm.ik.numeric.damping"); drop it.
    parts = _strip_tags(model, [str(p) for p in err["loc"]])
    key = ".".join(p for p in parts if not p.isdigit())
    index = "".join(f"[{p}]" for p in parts if p.isdigit())
    where = f"'{key}{index}'"
    kind = err["type"]
    if kind == "extra_forbidden":
        parent, _, leaf = key.rpartition(".")
        hint = MOVED.get(key, "")
        if hint:
            return f"{source}: key {where} {hint}"
        known = known_keys(model, parent)
        close = difflib.get_close_matches(leaf, known, n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else f" (known keys: {', '.join(sorted(known))})"
        return f"{source}: unknown key {where}{hint}"
    if kind == "missing":
        return f"{source}: missing key {where}"
    if kind == "value_error":
        return f"{source}: {str(err['ctx']['error'])}"
    if kind == "union_tag_invalid":
        return f"{source}: {where} {err['msg'][0].lower() + err['msg'][1:]}"
    msg = err["msg"].replace("Input should be", "must be").replace("Tuple should have", "must have")
    got = err.get("input")
    return f"{source}: {where} {msg[0].lower() + msg[1:]} (got {got!r})"


# Keys that moved between files: the sentence says where they live now.
MOVED: dict[str, str] = {}


def _strip_tags(model: type[BaseModel], parts: list[str]) -> list[str]:
    """The location without the tags pydantic inserts after a discriminated union's field."""
    out: list[str] = []
    current: type[BaseModel] | None = model
    i = 0
    while i < len(parts):
        p = parts[i]
        out.append(p)
        field = current.model_fields.get(p) if current is not None and not p.isdigit() else None
        members = _union_models(field.annotation) if field is not None else []
        if len(members) > 1 and i + 1 < len(parts):
            tagged = {_tag_of(m): m for m in members}
            if parts[i + 1] in tagged:
                current = tagged[parts[i + 1]]
                i += 2
                continue
        current = _model_in(field.annotation) if field is not None else (current if p.isdigit() else None)
        i += 1
    return [p for p in out if not p.startswith("function-")]


def _union_models(ann: Any) -> list[type[BaseModel]]:
    out = []
    for arg in getattr(ann, "__args__", ()) or ():
        if isinstance(arg, type) and issubclass(arg, BaseModel):
            out.append(arg)
        else:
            out.extend(_union_models(arg))
    return out


def _tag_of(m: type[BaseModel]) -> str:
    for name in ("type", "kind"):
        f = m.model_fields.get(name)
        args = getattr(f.annotation, "__args__", ()) if f is not None else ()
        if args and isinstance(args[0], str):
            return args[0]
    return ""


def known_keys(model: type[BaseModel], parent: str) -> list[str]:
    for part in [p for p in parent.split(".") if p and not p.isdigit()]:
        field = model.model_fields.get(part)
        ann = getattr(field, "annotation", None)
        inner = _model_in(ann)
        if inner is None:
            return []
        model = inner
    return list(model.model_fields)


def _model_in(ann: Any) -> type[BaseModel] | None:
    if isinstance(ann, type) and issubclass(ann, BaseModel):
        return ann
    for arg in getattr(ann, "__args__", ()) or ():
        found = _model_in(arg)
        if found is not None:
            return found
    return None
