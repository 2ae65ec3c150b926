"""The dashboard's form fields (``frontend/js/fields.js``) next to the spec's JSON schema.

``fields.js`` holds plain literals (``export const NAME = {...}`` / ``[...]``);
:func:`read_fields_js` reads them without a JavaScript engine. :class:`SpecSchema`
walks the OpenAPI document the way ``frontend/js/schema.js`` does: a field is
named by its pydantic ``loc`` below the ExperimentSpec (``stimuli.0.push.amplitude_n``,
``controller.modules.ankle.tilt.gain``). :func:`field_locs` says where each
table of ``fields.js`` sits in the spec, as ``frontend/js/form.js`` builds it.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[2]
FIELDS_JS = REPO / "frontend" / "js" / "fields.js"

#: A module's joint and a stimulus index for the locs (any joint / index resolves alike).
JOINT = "ankle"


# ------------------------------------------------------------ fields.js
class _LiteralReader:
    """A JSON-like JavaScript literal: objects (bare or quoted keys), arrays,
    double-quoted strings, numbers, true/false/null, comments, trailing commas."""

    _SPACE = re.compile(r"(?:\s+|//[^\n]*|/\*.*?\*/)*", re.S)
    _STRING = re.compile(r'"(?:[^"\\\n]|\\.)*"')
    _NUMBER = re.compile(r"-?(?:\d[\d_]*(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?")
    _NAME = re.compile(r"[A-Za-z_$][\w$]*")

    def __init__(self, text: str, pos: int) -> None:
        self.text = text
        self.pos = pos

    def _skip(self) -> None:
        m = self._SPACE.match(self.text, self.pos)
        self.pos = m.end() if m else self.pos

    def _fail(self, what: str) -> ValueError:
        line = self.text.count("\n", 0, self.pos) + 1
        near = self.text[self.pos : self.pos + 30]
        return ValueError(f"fields.js line {line}: expected {what}, found {near!r}")

    def value(self) -> Any:
        self._skip()
        ch = self.text[self.pos : self.pos + 1]
        if ch == "{":
            return self._object()
        if ch == "[":
            return self._array()
        if ch == '"':
            m = self._STRING.match(self.text, self.pos)
            if not m:
                raise self._fail("a string")
            self.pos = m.end()
            return json.loads(m.group())
        m = self._NUMBER.match(self.text, self.pos)
        if m:
            self.pos = m.end()
            number = m.group().replace("_", "")
            return float(number) if any(c in number for c in ".eE") else int(number)
        m = self._NAME.match(self.text, self.pos)
        if m and m.group() in ("true", "false", "null"):
            self.pos = m.end()
            return {"true": True, "false": False, "null": None}[m.group()]
        raise self._fail("a literal value")

    def _punct(self, ch: str) -> bool:
        self._skip()
        if self.text.startswith(ch, self.pos):
            self.pos += 1
            return True
        return False

    def _object(self) -> dict[str, Any]:
        self.pos += 1
        out: dict[str, Any] = {}
        while not self._punct("}"):
            self._skip()
            m = self._NAME.match(self.text, self.pos) or self._STRING.match(self.text, self.pos)
            if not m:
                raise self._fail("a key")
            self.pos = m.end()
            key = json.loads(m.group()) if m.group().startswith('"') else m.group()
            if not self._punct(":"):
                raise self._fail("':'")
            out[key] = self.value()
            if not self._punct(","):
                if not self._punct("}"):
                    raise self._fail("',' or '}'")
                break
        return out

    def _array(self) -> list[Any]:
        self.pos += 1
        out: list[Any] = []
        while not self._punct("]"):
            out.append(self.value())
            if not self._punct(","):
                if not self._punct("]"):
                    raise self._fail("',' or ']'")
                break
        return out


def read_fields_js(path: Path = FIELDS_JS) -> dict[str, Any]:
    """Every ``export const NAME = <object or array literal>`` of ``fields.js``, by name."""
    text = path.read_text(encoding="utf-8")
    out: dict[str, Any] = {}
    for m in re.finditer(r"^export const (\w+)\s*=\s*(?=[\[{])", text, re.M):
        out[m.group(1)] = _LiteralReader(text, m.end()).value()
    return out


@dataclass(frozen=True)
class FormField:
    """One field of a fields.js table and its loc in the spec."""

    table: str
    loc: str
    field: dict[str, Any]

    @property
    def scale(self) -> float:
        return float(self.field.get("scale", 1))

    @property
    def numeric(self) -> bool:
        return "kind" not in self.field


def field_locs(tables: dict[str, Any]) -> Iterator[FormField]:
    """Where form.js puts each table's fields in the spec (one joint, stimulus 0)."""
    for protocol, proto in tables["PROTOCOLS"].items():
        for f in proto["fields"]:
            yield FormField("PROTOCOLS", f"stimuli.0.{protocol}.{f['key']}", f)
        start = tables["START_FIELD"]
        yield FormField("START_FIELD", f"stimuli.0.{protocol}.{start['key']}", start)
    for table, prefix in (
        ("BODY_FIELDS", "body."),
        ("TRIAL_FIELDS", ""),
        ("SERVO_FIELDS", f"controller.modules.{JOINT}."),
        ("NOISE_FIELDS", "noise."),
    ):
        for f in tables[table]:
            yield FormField(table, prefix + f["key"], f)
    yield FormField(
        "N_LINKS_FIELD", "body." + tables["N_LINKS_FIELD"]["key"], tables["N_LINKS_FIELD"]
    )
    for estimate, *_ in tables["ESTIMATES"]:
        for f in tables["ESTIMATE_FIELDS"]:
            yield FormField(
                "ESTIMATE_FIELDS", f"controller.modules.{JOINT}.{estimate}.{f['key']}", f
            )


#: The exports of fields.js that :func:`field_locs` knows (a new table must be added there).
KNOWN_TABLES = {
    "PROTOCOLS",
    "START_FIELD",
    "BODY_CHAINS",
    "BODY_FIELDS",
    "N_LINKS_FIELD",
    "TRIAL_FIELDS",
    "SERVO_FIELDS",
    "ESTIMATES",
    "ESTIMATE_FIELDS",
    "NOISE_FIELDS",
}


# ------------------------------------------------------------ the schema
@dataclass(frozen=True)
class Bounds:
    """A numeric field's allowed range in spec units (None: unbounded on that side)."""

    min: float | None = None
    max: float | None = None
    min_exclusive: bool = False
    max_exclusive: bool = False

    def scaled(self, scale: float) -> Bounds:
        def s(v: float | None) -> float | None:
            return None if v is None else float(f"{v * scale:.12g}")

        return Bounds(s(self.min), s(self.max), self.min_exclusive, self.max_exclusive)

    def admits(self, v: float) -> bool:
        low = self.min is not None and (v <= self.min if self.min_exclusive else v < self.min)
        high = self.max is not None and (v >= self.max if self.max_exclusive else v > self.max)
        return not (low or high)


class SpecSchema:
    """The ExperimentSpec in an OpenAPI document: the body of ``POST /api/runs``."""

    def __init__(self, doc: dict[str, Any]) -> None:
        self.doc = doc
        body = doc["paths"]["/api/runs"]["post"]["requestBody"]["content"]["application/json"]
        self.root = self._deref(body["schema"])

    def _deref(self, node: Any) -> Any:
        while isinstance(node, dict) and "$ref" in node:
            target: Any = self.doc
            for part in node["$ref"].removeprefix("#/").split("/"):
                target = target[part.replace("~1", "/").replace("~0", "~")]
            node = target
        return node

    def _unwrap(self, node: Any) -> Any:
        node = self._deref(node)
        if isinstance(node, dict) and "anyOf" in node:
            real = [n for n in node["anyOf"] if n.get("type") != "null"]
            if len(real) == 1:
                return self._unwrap(real[0])
        return node

    def _child(self, node: Any, part: str) -> Any:
        if not isinstance(node, dict):
            return None
        if part in node.get("properties", {}):
            return node["properties"][part]
        if node.get("type") == "array" and "items" in node and part.isdigit():
            return node["items"]
        if "oneOf" in node and "mapping" in node.get("discriminator", {}):
            ref = node["discriminator"]["mapping"].get(part)
            return {"$ref": ref} if ref else None
        for pattern, value in node.get("patternProperties", {}).items():
            if re.search(pattern, part):
                return value
        extra = node.get("additionalProperties")
        return extra if isinstance(extra, dict) else None

    def field_at(self, loc: str) -> dict[str, Any] | None:
        """The (non-null) schema of the field at ``loc``, or None if the spec has none."""
        node = self.root
        for part in loc.split("."):
            node = self._child(self._unwrap(node), part)
            if node is None:
                return None
        out = self._unwrap(node)
        return out if isinstance(out, dict) else None

    def bounds_at(self, loc: str) -> Bounds:
        f = self.field_at(loc)
        if f is None:
            raise KeyError(loc)
        lo, lo_x = (
            (f["exclusiveMinimum"], True) if "exclusiveMinimum" in f else (f.get("minimum"), False)
        )
        hi, hi_x = (
            (f["exclusiveMaximum"], True) if "exclusiveMaximum" in f else (f.get("maximum"), False)
        )
        return Bounds(lo, hi, lo_x and lo is not None, hi_x and hi is not None)


def lab_openapi(tmp: Path) -> dict[str, Any]:
    """The OpenAPI document of a lab server app (no workers started)."""
    from declab.server import create_app
    from declab.server.settings import Settings

    settings = Settings(data_root=tmp / "data", presets_dir=tmp / "presets", workers=0, auth="off")
    return create_app(settings).openapi()
