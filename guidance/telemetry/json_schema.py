"""The telemetry schema as a JSON Schema document (draft 2020-12), for subscribers in any
language.

`document()` builds it from the field definitions of `schema` (no field is defined here);
`text()` is the document as the JSON text that ships in the package,
`guidance/telemetry/telemetry.schema.json` (read it with `importlib.resources`), and in
`docs/telemetry.schema.json`. A test keeps both files equal to `text()`; after a change to
the schema, write them again with

    python -m guidance.telemetry.json_schema --write

(without `--write` it prints the document). Building the document reads and writes nothing;
only that command does.

The kind of a message is not one of its fields but the last chunk of its key
(`KEY_LAYOUT`); events carry a field `kind`, which is the event's own kind. So the document
has one definition per message kind, `#/$defs/<kind>`, each self-contained (no `$ref`);
its root accepts a message of any kind (`oneOf`: the kinds' required and forbidden fields
tell them apart). What `schema.validate` checks and JSON Schema cannot say is listed in
`NOT_EXPRESSED` and in the document's description.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from collections.abc import Sequence
from pathlib import Path

from guidance.telemetry import schema

DIALECT = "https://json-schema.org/draft/2020-12/schema"
SCHEMA_ID = f"urn:uuv-guidance:telemetry:schema-version-{schema.SCHEMA_VERSION}"
"""The document's `$id`; a definition is `SCHEMA_ID + "#/$defs/<kind>"`."""
FILE_NAME = "telemetry.schema.json"
KEY_LAYOUT = "<prefix>/<vehicle>/guidance/<kind>"
"""The zenoh key a message is published under (`publisher.message_key`)."""
ENCODING = "application/json"
"""The zenoh encoding of every message."""

NOT_EXPRESSED: tuple[str, ...] = (
    "in a `mission`, `waypoints_global` has as many points as `waypoints_ned_m`",
    "every number is finite: JSON has no NaN or infinity, but a parser may hand a validator"
    " one (Python's json reads `NaN`, `Infinity` and `1e400`), which this document lets pass",
)
"""What `schema.validate` checks that this document does not (cross-field checks, and one
that JSON Schema leaves to the JSON parser)."""

JsonObject = dict[str, object]

_TYPES: dict[schema.FieldType, str] = {
    schema.FieldType.NUMBER: "number",
    schema.FieldType.INTEGER: "integer",
    schema.FieldType.STRING: "string",
}
_SCALAR: JsonObject = {
    "anyOf": [{"type": name} for name in ("string", "number", "boolean", "null")]
}


def _point(ranges: Sequence[tuple[float, float]] = ()) -> JsonObject:
    """[number, number, number or null]; `ranges` bound the first coordinates."""
    coordinates: list[JsonObject] = [{"type": "number"}, {"type": "number"}]
    for coordinate, (low, high) in zip(coordinates, ranges, strict=False):
        coordinate.update(minimum=low, maximum=high)
    coordinates.append({"type": ["number", "null"]})
    return {"type": "array", "prefixItems": coordinates, "minItems": 3, "maxItems": 3}


def _object(
    fields: Sequence[schema.Field], geographic: Sequence[str] = (), *, extras: bool = False
) -> JsonObject:
    """An object of `fields`: each present unless optional; other fields forbidden, or with
    `extras` allowed as `schema.EVENT_EXTRA_RULE` says."""
    result: JsonObject = {
        "type": "object",
        "properties": {field.name: _value(field, field.name in geographic) for field in fields},
        "required": [field.name for field in fields if not field.optional],
    }
    if not extras:
        result["additionalProperties"] = False
        return result
    result["additionalProperties"] = {
        "description": schema.EVENT_EXTRA_RULE,
        "anyOf": [_SCALAR, {"type": "array", "items": _SCALAR}],
    }
    names: JsonObject = {"pattern": schema.NAME_PATTERN}
    unmatched = [field.name for field in fields if not _matches_name(field.name)]
    if unmatched:  # the defined fields need not follow the rule for extra ones
        names = {"anyOf": [{"enum": unmatched}, names]}
    result["propertyNames"] = names
    return result


def _matches_name(name: str) -> bool:
    return re.match(schema.NAME_PATTERN, name) is not None


def _value(field: schema.Field, geographic: bool = False) -> JsonObject:
    """The schema of one field's value."""
    kind = field.type
    if (field.choices or field.pattern) and kind is not schema.FieldType.STRING:
        raise ValueError(f"{field.name}: choices and patterns are for strings")
    if (field.minimum is not None or field.maximum is not None) and kind not in (
        schema.FieldType.NUMBER,
        schema.FieldType.INTEGER,
    ):
        raise ValueError(f"{field.name}: bounds are for numbers and integers")
    if bool(field.items) != (kind is schema.FieldType.RECORDS):
        raise ValueError(f"{field.name}: items are for, and only for, arrays of objects")
    point = _point((schema.LATITUDE_DEG, schema.LONGITUDE_DEG) if geographic else ())
    result: JsonObject
    if kind in _TYPES:
        result = {"type": _TYPES[kind]}
    elif kind is schema.FieldType.NUMBERS:
        result = {"type": "array", "items": {"type": "number"}}
    elif kind is schema.FieldType.STRINGS:
        result = {"type": "array", "items": {"type": "string"}}
    elif kind is schema.FieldType.POINT:
        result = point
    elif kind is schema.FieldType.POINTS:
        result = {"type": "array", "items": point}
    elif kind is schema.FieldType.COUNTS:
        result = {
            "type": "object",
            "propertyNames": {"pattern": schema.NAME_PATTERN},
            "additionalProperties": {"type": "integer", "minimum": 0},
        }
    else:  # RECORDS
        result = {"type": "array", "minItems": 1, "items": _object(field.items)}
    if field.choices:
        result["enum"] = list(field.choices)
    if field.pattern:
        anchored = field.pattern.startswith("^")  # validate() matches from the start
        result["pattern"] = field.pattern if anchored else f"^(?:{field.pattern})"
    if field.minimum is not None:
        result["minimum"] = _number(field.minimum)
    if field.maximum is not None:
        result["maximum"] = _number(field.maximum)
    if field.nullable:
        result["type"] = [result["type"], "null"]
        if field.choices:
            result["enum"] = [*field.choices, None]
    if field.name == schema.VERSION_FIELD and field in schema.ENVELOPE:
        result["const"] = schema.SCHEMA_VERSION
    return {"description": field.description, **result}


def _number(value: float) -> float | int:
    """A bound as JSON writes it best: 0, not 0.0."""
    return int(value) if float(value).is_integer() else value


def _kind(kind: str) -> JsonObject:
    key = KEY_LAYOUT.replace("<kind>", kind)
    definition = _object(
        schema.fields(kind), schema.GEOGRAPHIC_POINTS.get(kind, ()), extras=kind == "event"
    )
    return {
        "title": f"{kind} message",
        "description": f"A `{kind}` message, published under `{key}`: the envelope fields"
        " and the fields of its kind.",
        **definition,
    }


def document() -> JsonObject:
    """The JSON Schema document of every message kind."""
    kinds = ", ".join(f"`{kind}`" for kind in schema.KINDS)
    description = (
        f"Telemetry of the uuv-guidance service, schema version {schema.SCHEMA_VERSION}. Each"
        f" zenoh sample is one JSON object (encoding `{ENCODING}`, UTF-8) published under"
        f" `{KEY_LAYOUT}`, kind one of {kinds}. The kind is the key's last chunk, not a field"
        " (an event's field `kind` is what happened), so validate a message against the"
        f" definition of its key's kind, `{SCHEMA_ID}#/$defs/<kind>`; each definition is"
        " self-contained and may also be taken out and used alone. The root accepts a message"
        " of any kind. Integers follow JSON Schema: a number without a fractional part. Not"
        " said here but checked by `guidance.telemetry.schema.validate()`: "
        + "; ".join(NOT_EXPRESSED)
        + ". The subscriber tools also check that `vehicle` equals the key's vehicle chunk."
        " Field tables: docs/telemetry.md."
    )
    return {
        "$schema": DIALECT,
        "$id": SCHEMA_ID,
        "title": f"uuv-guidance telemetry, schema version {schema.SCHEMA_VERSION}",
        "description": description,
        "oneOf": [{"$ref": f"#/$defs/{kind}"} for kind in schema.KINDS],
        "$defs": {kind: _kind(kind) for kind in schema.KINDS},
    }


def text() -> str:
    """The document as the JSON text of the shipped files."""
    return json.dumps(document(), indent=2, ensure_ascii=False) + "\n"


PACKAGE_FILE = Path(__file__).with_name(FILE_NAME)
DOCS_FILE = Path(__file__).resolve().parents[2] / "docs" / FILE_NAME
"""Where the document is written: in the package, and in a checkout's docs."""


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m guidance.telemetry.json_schema",
        description="Print the telemetry's JSON Schema document, or write its two files.",
    )
    parser.add_argument(
        "--write", action="store_true", help=f"write {PACKAGE_FILE.name} in the package and docs"
    )
    args = parser.parse_args(argv)
    if not args.write:
        sys.stdout.write(text())
        return 0
    if not DOCS_FILE.parent.is_dir():
        print(f"no docs folder at {DOCS_FILE.parent}: --write needs a checkout", file=sys.stderr)
        return 2
    for path in (PACKAGE_FILE, DOCS_FILE):
        path.write_text(text(), encoding="utf-8")
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
