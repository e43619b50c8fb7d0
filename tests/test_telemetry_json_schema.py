"""The telemetry's JSON Schema document (guidance/telemetry/json_schema.py): a valid draft
2020-12 schema, shipped in the package and in docs/ exactly as generated; every message of a
real flight (the stub, the service and `guidance record` over zenoh on loopback) conforms to
it; broken messages fail it where they are broken; and it agrees with `schema.validate()` on
messages made by hypothesis, except for the checks the document says it cannot make."""

from __future__ import annotations

import copy
import importlib.resources
import json
import math
import re
import tomllib
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import zenoh
from hypothesis import given, settings
from hypothesis import strategies as st
from jsonschema import Draft202012Validator
from referencing import Registry, Resource
from test_telemetry_schema import (
    EXAMPLES,
    event_message,
    mission_message,
    setpoint_message,
    setpoint_sample,
    state_message,
)
from test_telemetry_service import record_demo_flight

from guidance.telemetry import json_schema, schema
from guidance.telemetry.keys import message_key
from guidance.telemetry.recording import read_recording

ROOT = Path(__file__).resolve().parent.parent
Message = dict[str, Any]


def shipped_text() -> str:
    """The document as an installed package holds it."""
    resource = importlib.resources.files("guidance.telemetry").joinpath(json_schema.FILE_NAME)
    return resource.read_text(encoding="utf-8")


SHIPPED: dict[str, Any] = json.loads(shipped_text())
REGISTRY: Registry[Any] = Registry().with_resource(SHIPPED["$id"], Resource.from_contents(SHIPPED))
ANY_KIND = Draft202012Validator(SHIPPED, registry=REGISTRY)
BY_KIND = {
    kind: Draft202012Validator({"$ref": f"{SHIPPED['$id']}#/$defs/{kind}"}, registry=REGISTRY)
    for kind in schema.KINDS
}
"""Each kind's definition by its URI, as a subscriber picks it from the message's key."""

_COUNT_MISMATCH = re.compile(r"^waypoints_global: \d+ points, waypoints_ned_m has \d+$")


def expressible(problems: list[str]) -> list[str]:
    """`validate()`'s problems less the one cross-field check the document cannot make (the
    other, finite numbers, cannot arise from JSON text, which these tests go through)."""
    return [problem for problem in problems if not _COUNT_MISMATCH.match(problem)]


def as_json(message: object) -> Any:
    """The message as a subscriber decodes it (JSON text has no NaN, tuples or int keys)."""
    return json.loads(json.dumps(message, allow_nan=False))


# The document itself.


def test_the_document_is_a_draft_2020_12_schema_with_a_definition_per_kind() -> None:
    Draft202012Validator.check_schema(SHIPPED)
    assert SHIPPED["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    assert SHIPPED["$id"] == json_schema.SCHEMA_ID
    assert str(schema.SCHEMA_VERSION) in SHIPPED["title"]
    assert list(SHIPPED["$defs"]) == list(schema.KINDS)
    assert SHIPPED["oneOf"] == [{"$ref": f"#/$defs/{kind}"} for kind in schema.KINDS]
    for not_expressed in json_schema.NOT_EXPRESSED:
        assert not_expressed in SHIPPED["description"]
    for kind, definition in SHIPPED["$defs"].items():
        Draft202012Validator.check_schema(definition)
        assert "$ref" not in json.dumps(definition)  # self-contained: usable on its own
        example = as_json(EXAMPLES[kind]())
        assert Draft202012Validator(definition).is_valid(example)
        assert BY_KIND[kind].is_valid(example)
        assert ANY_KIND.is_valid(example)
        assert [k for k in schema.KINDS if BY_KIND[k].is_valid(example)] == [kind]


def test_the_document_has_every_field_of_the_schema_with_its_description() -> None:
    for kind in schema.KINDS:
        definition = SHIPPED["$defs"][kind]
        spec = schema.fields(kind)
        assert list(definition["properties"]) == [f.name for f in spec]
        assert definition["required"] == [f.name for f in spec if not f.optional]
        for field in spec:
            assert definition["properties"][field.name]["description"] == field.description
    sample = SHIPPED["$defs"]["setpoint"]["properties"]["setpoints"]["items"]
    assert list(sample["properties"]) == [f.name for f in schema.SETPOINT_SAMPLE]
    assert sample["additionalProperties"] is False
    assert SHIPPED["$defs"]["event"]["additionalProperties"]["description"] == (
        schema.EVENT_EXTRA_RULE
    )


def test_both_shipped_files_are_the_generated_document() -> None:
    stale = "stale: python -m guidance.telemetry.json_schema --write"
    text = json_schema.text()
    for path in (json_schema.PACKAGE_FILE, ROOT / "docs" / json_schema.FILE_NAME):
        assert path.read_text(encoding="utf-8") == text, f"{path} is {stale}"
    assert shipped_text() == text
    assert json_schema.DOCS_FILE == ROOT / "docs" / json_schema.FILE_NAME
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    package_data = pyproject["tool"]["setuptools"]["package-data"]["guidance.telemetry"]
    assert json_schema.FILE_NAME in package_data


def test_the_command_prints_the_document_and_writes_both_files(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    assert json_schema.main([]) == 0
    assert capsys.readouterr().out == json_schema.text()
    package, docs = tmp_path / "package.json", tmp_path / "docs" / "doc.json"
    monkeypatch.setattr(json_schema, "PACKAGE_FILE", package)
    monkeypatch.setattr(json_schema, "DOCS_FILE", docs)
    assert json_schema.main(["--write"]) == 2  # no docs folder: not a checkout
    assert not package.exists()
    docs.parent.mkdir()
    assert json_schema.main(["--write"]) == 0
    assert package.read_text(encoding="utf-8") == docs.read_text(encoding="utf-8")
    assert json.loads(package.read_text(encoding="utf-8")) == json_schema.document()


def test_the_document_names_the_keys_and_the_encoding_the_publisher_uses() -> None:
    for kind in schema.KINDS:
        key = message_key("<prefix>", "<vehicle>", kind)
        assert key == json_schema.KEY_LAYOUT.replace("<kind>", kind)
        assert f"`{key}`" in SHIPPED["$defs"][kind]["description"]
    assert str(zenoh.Encoding.APPLICATION_JSON) == json_schema.ENCODING
    assert f"`{json_schema.KEY_LAYOUT}`" in SHIPPED["description"]
    assert f"`{json_schema.ENCODING}`" in SHIPPED["description"]


# A real flight.


@pytest.fixture(scope="module")
def flown(tmp_path_factory: pytest.TempPathFactory) -> list[tuple[str, Message]]:
    """(kind, message) of every message a `guidance record` process received from a SITL
    flight (`guidance demo`: the stub, a ground station and the service), first to last."""
    recording = record_demo_flight(tmp_path_factory.mktemp("flight"))
    samples = read_recording(recording).samples
    return [(s.kind, s.message) for s in samples if s.kind in schema.KINDS and s.message]


def test_every_message_of_a_recorded_flight_conforms_to_its_kinds_definition(
    flown: list[tuple[str, Message]],
) -> None:
    counts = Counter(kind for kind, _ in flown)
    assert set(counts) == set(schema.KINDS), counts
    for kind, message in flown:
        errors = [
            f"{list(e.absolute_path)}: {e.message}" for e in BY_KIND[kind].iter_errors(message)
        ]
        assert errors == [], (kind, message)
        assert schema.validate(kind, message) == []
        assert ANY_KIND.is_valid(message)
        assert [k for k in schema.KINDS if BY_KIND[k].is_valid(message)] == [kind]
    states = [m for k, m in flown if k == "state"]
    assert {"tracking", "done", "stopped"} <= {m["state"] for m in states}
    assert "counters" in states[-1]  # the last sample, with its optional fields
    events = {m["kind"] for k, m in flown if k == "event"}
    assert {"state", "autopilot", "mission_done"} <= events
    assert (
        sum(len(schema.setpoints_in(m)) for k, m in flown if k == "setpoint") > counts["setpoint"]
    )


# Broken messages: each fails with one error, where it is broken.


def _without(make: Callable[[], Message], name: str) -> Callable[[], Message]:
    def build() -> Message:
        message = make()
        del message[name]
        return message

    return build


def _sample_without(name: str) -> Message:
    sample = setpoint_sample()
    del sample[name]
    return setpoint_message() | {"setpoints": [setpoint_sample(), sample]}


_NED = [[1.0, 1.0, 2.0], [3.0, 3.0, None]]
_GLOBAL = [[47.1, 8.5, -2.0], [47.10002, 8.50003, None]]

# (kind, message, where the document's error is, its keyword, how validate() begins)
BROKEN: list[tuple[str, Callable[[], Message], list[str | int], str, str]] = [
    ("state", lambda: state_message(x_m="1.0"), ["x_m"], "type", "x_m: expected a number"),
    ("state", lambda: state_message(leg=1.5), ["leg"], "type", "leg: expected an integer"),
    ("state", lambda: state_message(seq=True), ["seq"], "type", "seq: expected an integer"),
    ("state", lambda: state_message(surge_m_s=None), ["surge_m_s"], "type", "surge_m_s: must"),
    ("state", _without(state_message, "controller"), [], "required", "controller: required"),
    ("state", lambda: state_message(state="cruising"), ["state"], "enum", "state: must be one"),
    ("state", lambda: state_message(leg=-1), ["leg"], "minimum", "leg: must be at least 0"),
    ("state", lambda: state_message(knots=3.0), [], "additionalProperties", "knots: unknown"),
    ("state", lambda: state_message(schema_version=1), ["schema_version"], "const", "schema_v"),
    ("state", lambda: state_message(counters={"Faults": 1}), ["counters"], "pattern", "counte"),
    (
        "state",
        lambda: state_message(counters={"faults": -1}),
        ["counters", "faults"],
        "minimum",
        "counters: faults: must be at least 0",
    ),
    ("setpoint", lambda: setpoint_message() | {"setpoints": "x"}, ["setpoints"], "type", "setp"),
    ("setpoint", lambda: setpoint_message() | {"setpoints": []}, ["setpoints"], "minItems", "s"),
    ("setpoint", _without(setpoint_message, "setpoints"), [], "required", "setpoints: requir"),
    ("setpoint", lambda: setpoint_message() | {"t_s": 1.0}, [], "additionalProperties", "t_s"),
    (
        "setpoint",
        lambda: setpoint_message(surge_m_s="fast"),
        ["setpoints", 1, "surge_m_s"],
        "type",
        "setpoints[1].surge_m_s: expected a number",
    ),
    (
        "setpoint",
        lambda: setpoint_message(type_mask=70000),
        ["setpoints", 1, "type_mask"],
        "maximum",
        "setpoints[1].type_mask: must be at most 65535",
    ),
    (
        "setpoint",
        lambda: _sample_without("reason"),
        ["setpoints", 1],
        "required",
        "setpoints[1].reason: required field is missing",
    ),
    (
        "setpoint",
        lambda: setpoint_message(speed_knots=3.0),
        ["setpoints", 1],
        "additionalProperties",
        "setpoints[1].speed_knots: unknown field",
    ),
    (
        "setpoint",
        lambda: setpoint_message() | {"setpoints": [setpoint_sample(), 1.0]},
        ["setpoints", 1],
        "type",
        "setpoints[1]: expected an object",
    ),
    ("mission", lambda: mission_message(source_count="4"), ["source_count"], "type", "source"),
    ("mission", lambda: mission_message(source_count=False), ["source_count"], "type", "sourc"),
    ("mission", _without(mission_message, "leg_speeds_m_s"), [], "required", "leg_speeds_m_s"),
    ("mission", lambda: mission_message(knots=1), [], "additionalProperties", "knots: unknown"),
    (
        "mission",
        lambda: mission_message(waypoints_ned_m=[[1.0, 1.0], _NED[1]]),
        ["waypoints_ned_m", 0],
        "minItems",
        "waypoints_ned_m[0]: expected an array of 3 numbers",
    ),
    (
        "mission",
        lambda: mission_message(waypoints_ned_m=[[1.0, None, 2.0], _NED[1]]),
        ["waypoints_ned_m", 0, 1],
        "type",
        "waypoints_ned_m[0][1]: expected a number",
    ),
    (
        "mission",
        lambda: mission_message(waypoints_global=[_GLOBAL[0], [91.0, 8.5, None]]),
        ["waypoints_global", 1, 0],
        "maximum",
        "waypoints_global[1]: latitude or longitude out of range",
    ),
    (
        "mission",
        lambda: mission_message(waypoints_global=[_GLOBAL[0], [47.0, -180.5, None]]),
        ["waypoints_global", 1, 1],
        "minimum",
        "waypoints_global[1]: latitude or longitude out of range",
    ),
    (
        "mission",
        lambda: mission_message(origin_global=[47.0, 8.0, 0.0, 1.0]),
        ["origin_global"],
        "maxItems",
        "origin_global: expected an array of 3 numbers",
    ),
    ("mission", lambda: mission_message(skipped_items=[3]), ["skipped_items", 0], "type", "sk"),
    ("event", lambda: event_message(message=3), ["message"], "type", "message: expected a"),
    ("event", lambda: event_message(t_s="now"), ["t_s"], "type", "t_s: expected a number"),
    ("event", _without(event_message, "kind"), [], "required", "kind: required field"),
    ("event", lambda: event_message(kind="Fault!"), ["kind"], "pattern", "kind: must match"),
    ("event", lambda: event_message(Bad=1), [], "pattern", "Bad: extra event field names"),
    ("event", lambda: event_message(detail={"a": 1}), ["detail"], "anyOf", "detail: expected"),
    ("event", lambda: event_message(values=[1.0, [2.0]]), ["values"], "anyOf", "values[1]: "),
]


@pytest.mark.parametrize(
    ("kind", "make", "path", "keyword", "problem"),
    BROKEN,
    ids=[f"{case[0]}-{case[3]}-{'.'.join(map(str, case[2])) or 'message'}" for case in BROKEN],
)
def test_a_broken_message_fails_where_it_is_broken(
    kind: str,
    make: Callable[[], Message],
    path: list[str | int],
    keyword: str,
    problem: str,
) -> None:
    message = as_json(make())
    errors = [(list(e.absolute_path), e.validator) for e in BY_KIND[kind].iter_errors(message)]
    assert errors == [(path, keyword)]
    assert not ANY_KIND.is_valid(message)
    problems = schema.validate(kind, message)
    assert len(problems) == 1 and problems[0].startswith(problem), problems


def test_every_kind_has_each_sort_of_broken_message() -> None:
    sorts = {
        kind: {keyword for k, _, _, keyword, _ in BROKEN if k == kind} for kind in schema.KINDS
    }
    for kind in schema.KINDS:
        assert {"type", "required"} <= sorts[kind]
    assert "enum" in sorts["state"]  # the kinds with no enum break a range or a pattern
    assert {"additionalProperties"} <= sorts["state"] & sorts["setpoint"] & sorts["mission"]
    nested = [path for k, _, path, _, _ in BROKEN if k == "setpoint" and len(path) > 1]
    assert len(nested) >= 4  # inside the batch


def test_events_take_extra_snake_case_fields_of_scalars_and_arrays_of_them() -> None:
    message = event_message(final_error_m=0.1, ok=True, items=["a", 1, None], missing=None)
    assert BY_KIND["event"].is_valid(as_json(message))
    assert schema.validate("event", message) == []


def test_what_the_document_cannot_say_is_what_validate_alone_rejects() -> None:
    short = as_json(mission_message(waypoints_global=[_GLOBAL[0]]))
    assert BY_KIND["mission"].is_valid(short)
    assert schema.validate("mission", short) == [
        "waypoints_global: 1 points, waypoints_ned_m has 2"
    ]
    assert expressible(schema.validate("mission", short)) == []
    for not_finite in (math.nan, math.inf, json.loads("1e400")):
        message = state_message(x_m=not_finite)
        assert BY_KIND["state"].is_valid(message)
        assert schema.validate("state", message) == [f"x_m: must be finite, got {not_finite}"]


# Agreement with validate(), on messages hypothesis makes.

_NAMES = st.one_of(st.from_regex(schema.NAME_PATTERN, fullmatch=True), st.text(max_size=6))
_SCALARS = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(),
    st.integers(-3, 3).map(float),
    st.floats(allow_nan=False, allow_infinity=False),
    st.text(max_size=6),
)
_JSON_VALUES = st.recursive(
    _SCALARS,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(_NAMES, inner, max_size=3),
    max_leaves=8,
)


def _numbers(low: float | None = None, high: float | None = None) -> st.SearchStrategy[Any]:
    return st.one_of(
        st.floats(low, high, allow_nan=False, allow_infinity=False),
        st.integers(
            None if low is None else math.ceil(low), None if high is None else math.floor(high)
        ),
    )


def _points(geographic: bool) -> st.SearchStrategy[list[Any]]:
    ranges = [(-90.0, 90.0), (-180.0, 180.0)] if geographic else [(None, None), (None, None)]
    return st.tuples(
        *(_numbers(low, high) for low, high in ranges), st.one_of(st.none(), _numbers())
    ).map(list)


def valid_values(field: schema.Field, geographic: bool = False) -> st.SearchStrategy[Any]:
    """Values `field` takes in a conforming message."""
    kind = field.type
    strategy: st.SearchStrategy[Any]
    if kind is schema.FieldType.NUMBER:
        strategy = _numbers(field.minimum, field.maximum)
    elif kind is schema.FieldType.INTEGER:
        low = int(field.minimum) if field.minimum is not None else None
        high = int(field.maximum) if field.maximum is not None else None
        strategy = st.integers(low, high) | st.integers(low, high).map(float)
        if field.name == schema.VERSION_FIELD:
            strategy = st.sampled_from([schema.SCHEMA_VERSION, float(schema.SCHEMA_VERSION)])
    elif kind is schema.FieldType.STRING and field.choices:
        strategy = st.sampled_from(field.choices)
    elif kind is schema.FieldType.STRING and field.pattern:
        strategy = st.from_regex(field.pattern)
    elif kind is schema.FieldType.STRING:
        strategy = st.text(max_size=8)
    elif kind is schema.FieldType.NUMBERS:
        strategy = st.lists(_numbers(), max_size=3)
    elif kind is schema.FieldType.STRINGS:
        strategy = st.lists(st.text(max_size=6), max_size=3)
    elif kind is schema.FieldType.POINT:
        strategy = _points(geographic)
    elif kind is schema.FieldType.POINTS:
        strategy = st.lists(_points(geographic), max_size=3)
    elif kind is schema.FieldType.COUNTS:
        strategy = st.dictionaries(
            st.from_regex(schema.NAME_PATTERN, fullmatch=True), st.integers(0), max_size=3
        )
    else:  # RECORDS
        strategy = st.lists(objects(field.items), min_size=1, max_size=3)
    return st.one_of(st.none(), strategy) if field.nullable else strategy


def near_values(field: schema.Field, geographic: bool = False) -> st.SearchStrategy[Any]:
    """A valid value of `field`, any JSON value, or one that breaks one rule of the field,
    each way as likely as the others."""
    return st.sampled_from(_near_options(field, geographic)).flatmap(lambda strategy: strategy)


def _near_options(field: schema.Field, geographic: bool) -> list[st.SearchStrategy[Any]]:
    return [valid_values(field, geographic), _JSON_VALUES, *rule_breakers(field, geographic)]


def _broken_points(geographic: bool) -> list[st.SearchStrategy[list[Any]]]:
    """Points that break one rule each: a coordinate too few or too many, a null or a string
    in place of a number, a latitude or longitude off the globe."""
    points = _points(geographic)
    options = [
        points.map(lambda p: p[:2]),
        points.map(lambda p: [*p, 1.0]),
        points.map(lambda p: [None, *p[1:]]),
        points.map(lambda p: [p[0], None, p[2]]),
        points.map(lambda p: [p[0], p[1], "1.0"]),
    ]
    if geographic:
        options.append(points.map(lambda p: [90.5, *p[1:]]))
        options.append(points.map(lambda p: [-91, *p[1:]]))
        options.append(points.map(lambda p: [p[0], 180.25, p[2]]))
        options.append(points.map(lambda p: [p[0], -181, p[2]]))
    return options


def _one_broken(valid: st.SearchStrategy[list[Any]], bad: st.SearchStrategy[Any]) -> Any:
    """A valid list with one item replaced by, or added as, a bad one."""

    @st.composite
    def build(draw: st.DrawFn) -> list[Any]:
        items = draw(valid)
        index = draw(st.integers(0, len(items)))
        return [*items[:index], draw(bad), *items[index + 1 :]]

    return build()


def rule_breakers(field: schema.Field, geographic: bool = False) -> list[st.SearchStrategy[Any]]:
    """Strategies for values of `field` that each break one rule, most of them only just."""
    kind, low, high = field.type, field.minimum, field.maximum
    options: list[st.SearchStrategy[Any]] = [st.text(max_size=4), st.booleans()]
    if not field.nullable:
        options.append(st.none())
    if kind in (schema.FieldType.NUMBER, schema.FieldType.INTEGER):
        if low is not None:
            options.append(st.floats(low - 2.0, low, exclude_max=True))
            options.append(st.integers(int(low) - 3, math.ceil(low) - 1))
        if high is not None:
            options.append(st.integers(math.floor(high) + 1, int(high) + 3))
    if kind is schema.FieldType.INTEGER:
        options.append(st.integers(0, 9).map(lambda n: n + 0.5))
        if field.name == schema.VERSION_FIELD:
            options.append(st.integers(1, 9).filter(lambda n: n != schema.SCHEMA_VERSION))
    if kind is schema.FieldType.STRING:
        options.append(st.sampled_from(["Cruising", "tracking ", "9lives", "", "a-b"]))
    if kind is schema.FieldType.NUMBERS:
        bad_number = st.one_of(st.none(), st.text(max_size=2), st.lists(_numbers(), max_size=1))
        options.append(_one_broken(st.lists(_numbers(), max_size=3), bad_number))
    if kind is schema.FieldType.STRINGS:
        valid = st.lists(st.text(max_size=3), max_size=3)
        options.append(_one_broken(valid, st.one_of(st.none(), _numbers(), st.booleans())))
    if kind is schema.FieldType.POINT:
        options += _broken_points(geographic)
    if kind is schema.FieldType.POINTS:
        points = st.lists(_points(geographic), max_size=3)
        options += [_one_broken(points, bad) for bad in _broken_points(geographic)]
        options.append(_one_broken(points, _SCALARS))
    if kind is schema.FieldType.COUNTS:
        counts = valid_values(field)
        names = st.from_regex(schema.NAME_PATTERN, fullmatch=True)
        bad_name = _NAMES.filter(lambda name: re.match(schema.NAME_PATTERN, name) is None)
        for bad_count in (st.integers(-3, -1), st.floats(0.1, 9.9), st.booleans(), st.text()):
            entry = st.tuples(counts, names, bad_count)
            options.append(entry.map(lambda c: {**c[0], c[1]: c[2]}))
        entry = st.tuples(counts, bad_name, st.integers(0))
        options.append(entry.map(lambda c: {**c[0], c[1]: c[2]}))
    if kind is schema.FieldType.RECORDS:
        item = objects(field.items).flatmap(lambda item: mutated_object(item, field.items))
        valid = st.lists(objects(field.items), min_size=1, max_size=3)
        options += [st.just([]), _one_broken(valid, item), _one_broken(valid, _SCALARS)]
    return options


@st.composite
def objects(
    draw: st.DrawFn, spec: tuple[schema.Field, ...], geographic: tuple[str, ...] = ()
) -> Message:
    """A conforming object of the fields of `spec` (optional ones sometimes left out)."""
    result: Message = {}
    for field in spec:
        if not field.optional or draw(st.booleans()):
            result[field.name] = draw(valid_values(field, field.name in geographic))
    return result


@st.composite
def conforming(draw: st.DrawFn, kind: str) -> Message:
    message = draw(objects(schema.fields(kind), schema.GEOGRAPHIC_POINTS.get(kind, ())))
    if kind == "mission":  # the cross-field rule: as many global points as local ones
        points = draw(st.lists(_points(True), min_size=len(message["waypoints_ned_m"])))
        message["waypoints_global"] = points[: len(message["waypoints_ned_m"])]
    if kind == "event":
        names = st.from_regex(schema.NAME_PATTERN, fullmatch=True)
        extras = st.dictionaries(names, _SCALARS | st.lists(_SCALARS, max_size=3), max_size=3)
        known = {field.name for field in schema.fields(kind)}
        message |= {k: v for k, v in draw(extras).items() if k not in known}
    return message


def mutated_object(
    item: Message, spec: tuple[schema.Field, ...], geographic: tuple[str, ...] = ()
) -> st.SearchStrategy[Message]:
    """`item` (an object of the fields of `spec`) with one change: a field set to a value of
    its shape, valid or just not, or to any JSON value; a field removed; one added."""

    @st.composite
    def change(draw: st.DrawFn) -> Message:
        result = copy.deepcopy(item)
        what = draw(st.sampled_from(["set", "set", "set", "remove", "add"]))
        if what == "add":
            result[draw(_NAMES)] = draw(_JSON_VALUES)
            return result
        field = draw(st.sampled_from(spec))
        if what == "remove":
            result.pop(field.name, None)
        else:
            result[field.name] = draw(near_values(field, field.name in geographic))
        return result

    return change()


@st.composite
def mutated(draw: st.DrawFn, message: Message, kind: str) -> Message:
    """`message` with one to three changes, each to the message or (mostly, in a batch) to
    one setpoint of its batch."""
    message = copy.deepcopy(message)
    for _ in range(draw(st.integers(1, 3))):
        batch = message.get("setpoints")
        if kind == "setpoint" and isinstance(batch, list) and batch and draw(st.integers(0, 3)):
            index = draw(st.integers(0, len(batch) - 1))
            if isinstance(batch[index], dict):
                batch[index] = draw(mutated_object(batch[index], schema.SETPOINT_SAMPLE))
            continue
        geographic = schema.GEOGRAPHIC_POINTS.get(kind, ())
        message = draw(mutated_object(message, schema.fields(kind), geographic))
    return message


def assert_agree(kind: str, message: Message) -> bool:
    """The document and validate() agree on `message`; whether it conforms."""
    message = as_json(message)
    by_document = BY_KIND[kind].is_valid(message)
    problems = schema.validate(kind, message)
    assert by_document == (expressible(problems) == []), (kind, message, problems)
    if by_document:
        assert ANY_KIND.is_valid(message)
    return by_document


@settings(max_examples=200, deadline=None)
@given(data=st.data())
def test_generated_messages_conform_to_both(data: st.DataObject) -> None:
    kind = data.draw(st.sampled_from(schema.KINDS))
    message = data.draw(conforming(kind))
    assert schema.validate(kind, message) == []
    assert assert_agree(kind, message)
    assert ANY_KIND.is_valid(as_json(message))


def _field_cases() -> list[tuple[str, bool, schema.Field, int]]:
    """(kind, in the batch, field, which change): every way `near_values` can change every
    field, each a case of its own so that none is left to chance; -1 removes the field, -2
    adds another."""
    cases = []
    for kind, in_batch, spec in [(k, False, schema.fields(k)) for k in schema.KINDS] + [
        ("setpoint", True, schema.SETPOINT_SAMPLE)
    ]:
        for field in spec:
            geographic = field.name in schema.GEOGRAPHIC_POINTS.get(kind, ())
            changes = len(_near_options(field, geographic))
            cases += [(kind, in_batch, field, change) for change in (*range(changes), -1, -2)]
    return cases


FIELD_CASES = _field_cases()


@pytest.mark.parametrize(
    ("kind", "in_batch", "field", "change"),
    FIELD_CASES,
    ids=[f"{k}-{'setpoints-' if b else ''}{f.name}-{c}" for k, b, f, c in FIELD_CASES],
)
@settings(max_examples=8, deadline=None)
@given(data=st.data())
def test_the_document_and_validate_agree_when_one_field_changes(
    kind: str, in_batch: bool, field: schema.Field, change: int, data: st.DataObject
) -> None:
    message = as_json(EXAMPLES[kind]())
    target = message
    if in_batch:
        target = data.draw(st.sampled_from(message["setpoints"]))
    geographic = field.name in schema.GEOGRAPHIC_POINTS.get(kind, ())
    if change >= 0:
        target[field.name] = data.draw(_near_options(field, geographic)[change])
    elif change == -1:
        target.pop(field.name, None)
    else:  # a field of any name, beside this one
        target[data.draw(_NAMES)] = data.draw(_JSON_VALUES)
    assert_agree(kind, message)


@pytest.mark.parametrize("kind", schema.KINDS)
@settings(max_examples=100, deadline=None)
@given(data=st.data())
def test_the_document_and_validate_agree_on_mutated_messages(
    kind: str, data: st.DataObject
) -> None:
    assert_agree(kind, data.draw(mutated(data.draw(conforming(kind)), kind)))


@settings(max_examples=300, deadline=None)
@given(data=st.data())
def test_the_document_and_validate_agree_on_mutations_of_the_real_flight(
    flown: list[tuple[str, Message]], data: st.DataObject
) -> None:
    kind, message = data.draw(st.sampled_from(flown))
    assert assert_agree(kind, message)
    assert_agree(kind, data.draw(mutated(message, kind)))
