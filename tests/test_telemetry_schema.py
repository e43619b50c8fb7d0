"""The telemetry schema: what it accepts, what it rejects and says, and that the documentation
carries it verbatim."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from guidance.telemetry import schema as telemetry_schema
from guidance.telemetry.schema import FIELDS, SCHEMA_VERSION, FieldType, fields, validate

DOCS = Path(__file__).resolve().parent.parent / "docs" / "telemetry.md"

ENVELOPE = {"schema_version": SCHEMA_VERSION, "vehicle": "sub1", "stamp_unix_s": 1.7e9, "seq": 3}


def state_message(**changes: object) -> dict[str, object]:
    message: dict[str, object] = {
        **ENVELOPE,
        "t_s": 12.5,
        "state": "tracking",
        "controller": "bio",
        "fault": None,
        "x_m": 1.0,
        "y_m": 2.0,
        "yaw_rad": 0.5,
        "reference_x_m": 1.2,
        "reference_y_m": 2.1,
        "reference_yaw_rad": 0.78,
        "virtual_x_m": 1.1,
        "virtual_y_m": 2.05,
        "virtual_yaw_rad": 0.6,
        "error_x_m": 0.1,
        "error_y_m": -0.05,
        "error_yaw_rad": 0.28,
        "v_vx": 0.3,
        "v_vy": 0.3,
        "v_vpsi": 0.1,
        "v_sx": 0.05,
        "v_sy": -0.02,
        "v_spsi": 0.2,
        "surge_m_s": 0.45,
        "yaw_rate_rad_s": 0.2,
        "cross_track_m": 0.04,
        "leg": 1,
        "path_time_s": 8.0,
    }
    message.update(changes)
    return message


def setpoint_sample(**changes: object) -> dict[str, object]:
    sample: dict[str, object] = {
        "stamp_unix_s": 1.7e9,
        "t_s": 12.5,
        "surge_m_s": 0.45,
        "yaw_rate_rad_s": 0.2,
        "type_mask": 1479,
        "reason": "track",
        "target_x_m": None,
        "target_y_m": None,
    }
    sample.update(changes)
    return sample


def setpoint_message(**changes: object) -> dict[str, object]:
    """A batch of two setpoints; `changes` apply to the second."""
    message: dict[str, object] = {
        **ENVELOPE,
        "setpoints": [setpoint_sample(), setpoint_sample(t_s=12.52, **changes)],
    }
    return message


def mission_message(**changes: object) -> dict[str, object]:
    message: dict[str, object] = {
        **ENVELOPE,
        "waypoints_ned_m": [[1.0, 1.0, 2.0], [3.0, 3.0, None]],
        "waypoints_global": [[47.1, 8.5, -2.0], [47.10002, 8.50003, None]],
        "leg_speeds_m_s": [0.5],
        "skipped_items": ["seq 2: DO_CHANGE_SPEED applied"],
        "source_count": 4,
        "origin_global": [47.09999, 8.49999, 0.0],
    }
    message.update(changes)
    return message


def event_message(**changes: object) -> dict[str, object]:
    message: dict[str, object] = {**ENVELOPE, "kind": "state", "message": "ready -> tracking"}
    message.update(changes)
    return message


EXAMPLES = {
    "state": state_message,
    "setpoint": setpoint_message,
    "mission": mission_message,
    "event": event_message,
}


@pytest.mark.parametrize("kind", telemetry_schema.KINDS)
def test_a_complete_message_of_each_kind_conforms_also_after_a_json_round_trip(kind: str) -> None:
    message = EXAMPLES[kind]()
    assert validate(kind, message) == []
    assert validate(kind, json.loads(json.dumps(message))) == []


@pytest.mark.parametrize("kind", telemetry_schema.KINDS)
def test_every_field_of_the_kind_is_in_the_example(kind: str) -> None:
    # Keeps the examples above honest: they exercise every field the schema defines.
    required = {f.name for f in fields(kind) if not f.optional}
    assert required <= set(EXAMPLES[kind]())


@pytest.mark.parametrize("kind", telemetry_schema.KINDS)
def test_each_required_field_missing_is_named(kind: str) -> None:
    for field in fields(kind):
        if field.optional:
            continue
        message = EXAMPLES[kind]()
        del message[field.name]
        assert validate(kind, message) == [f"{field.name}: required field is missing"]


@pytest.mark.parametrize("kind", ["state", "mission"])
def test_unknown_fields_are_rejected(kind: str) -> None:
    assert validate(kind, EXAMPLES[kind](speed_knots=3.0)) == ["speed_knots: unknown field"]


def test_each_setpoint_of_a_batch_is_checked_and_located() -> None:
    assert validate("setpoint", setpoint_message(speed_knots=3.0)) == [
        "setpoints[1].speed_knots: unknown field"
    ]
    sample = setpoint_sample()
    del sample["reason"]
    assert validate("setpoint", {**ENVELOPE, "setpoints": [sample]}) == [
        "setpoints[0].reason: required field is missing"
    ]
    assert validate("setpoint", setpoint_message(surge_m_s=math.nan)) == [
        "setpoints[1].surge_m_s: must be finite, got nan"
    ]
    assert validate("setpoint", {**ENVELOPE, "setpoints": []}) == [
        "setpoints: expected a non-empty array of objects, got []"
    ]
    assert validate("setpoint", {**ENVELOPE, "setpoints": [1.0]}) == [
        "setpoints[0]: expected an object, got a number"
    ]
    assert validate("setpoint", {**ENVELOPE, "setpoints": [], "t_s": 1.0}) == [
        "setpoints: expected a non-empty array of objects, got []",
        "t_s: unknown field",
    ]


def test_setpoints_in_reads_a_batch_and_nothing_else() -> None:
    message = setpoint_message(reason="done")
    assert [s["reason"] for s in telemetry_schema.setpoints_in(message)] == ["track", "done"]
    assert telemetry_schema.setpoints_in(state_message()) == []
    assert telemetry_schema.setpoints_in({"setpoints": "x"}) == []
    assert telemetry_schema.setpoints_in(None) == []


def test_nullable_fields_take_null_and_the_others_do_not() -> None:
    assert validate("state", state_message(virtual_x_m=None, v_vx=None, leg=None)) == []
    assert validate("state", state_message(surge_m_s=None)) == ["surge_m_s: must not be null"]
    assert validate("state", state_message(state=None)) == ["state: must not be null"]


@pytest.mark.parametrize(
    ("changes", "problem"),
    [
        ({"x_m": "1.0"}, "x_m: expected a number, got a string"),
        ({"x_m": True}, "x_m: expected a number, got a boolean"),
        ({"x_m": math.nan}, "x_m: must be finite, got nan"),
        ({"y_m": -math.inf}, "y_m: must be finite, got -inf"),
        ({"leg": 1.5}, "leg: expected an integer, got a number 1.5"),
        ({"leg": -1}, "leg: must be at least 0, got -1"),
        ({"state": "cruising"}, "state: must be one of"),
        ({"controller": 3}, "controller: expected a string, got a number"),
        ({"schema_version": 1}, "schema_version: expected 2, got 1"),
        ({"seq": "3"}, "seq: expected an integer, got a string"),
    ],
)
def test_wrong_values_in_a_state_are_named(changes: dict[str, object], problem: str) -> None:
    problems = validate("state", state_message(**changes))
    assert len(problems) == 1
    assert problems[0].startswith(problem)


def test_integers_follow_json_schema_a_number_without_fraction_is_an_integer() -> None:
    assert validate("state", state_message(leg=2.0)) == []
    assert validate("setpoint", setpoint_message(type_mask=1479.0)) == []
    assert validate("setpoint", setpoint_message(type_mask=70000)) == [
        "setpoints[1].type_mask: must be at most 65535, got 70000"
    ]


@pytest.mark.parametrize(
    ("changes", "problem"),
    [
        ({"waypoints_ned_m": [[1.0, 1.0]]}, "waypoints_ned_m[0]: expected an array of 3 numbers"),
        ({"waypoints_ned_m": "none"}, "waypoints_ned_m: expected an array of points, got a string"),
        ({"waypoints_ned_m": [[1.0, None, 2.0]]}, "waypoints_ned_m[0][1]: expected a number"),
        ({"leg_speeds_m_s": [0.5, math.nan]}, "leg_speeds_m_s[1]: must be finite"),
        ({"skipped_items": [3]}, "skipped_items[0]: expected a string, got a number"),
        ({"origin_global": [47.0, 8.0]}, "origin_global: expected an array of 3 numbers"),
        ({"source_count": False}, "source_count: expected an integer, got a boolean"),
    ],
)
def test_wrong_values_in_a_mission_are_named(changes: dict[str, object], problem: str) -> None:
    problems = validate("mission", mission_message(**changes))
    assert any(p.startswith(problem) for p in problems), problems


def test_a_mission_must_give_each_waypoint_in_both_frames_within_range() -> None:
    short = mission_message(waypoints_global=[[47.1, 8.5, -2.0]])
    assert validate("mission", short) == ["waypoints_global: 1 points, waypoints_ned_m has 2"]
    off_globe = mission_message(waypoints_global=[[47.1, 8.5, -2.0], [91.0, 8.5, -2.0]])
    assert validate("mission", off_globe) == [
        "waypoints_global[1]: latitude or longitude out of range"
    ]


def test_events_take_flat_snake_case_extras_and_reject_the_rest() -> None:
    fine = event_message(state="tracking", previous="ready", final_error_m=0.1, system=1, ok=True)
    assert validate("event", fine) == []
    assert validate("event", event_message(problems_list=["a", "b"], missing=None)) == []
    assert validate("event", event_message(Bad=1)) == [
        "Bad: extra event field names must be lower-case snake_case"
    ]
    assert validate("event", event_message(detail={"a": 1})) == [
        "detail: expected a string, number, boolean or null, got an object"
    ]
    assert validate("event", event_message(values=[1.0, [2.0]])) == [
        "values[1]: expected a string, number, boolean or null, got an array"
    ]
    assert validate("event", event_message(error_m=math.inf)) == [
        "error_m: must be finite, got inf"
    ]
    assert validate("event", event_message(kind="Fault!"))[0].startswith("kind: must match")


def test_not_an_object_and_unknown_kinds_are_reported() -> None:
    assert validate("state", [1, 2]) == ["message: expected an object, got an array"]
    assert validate("state", None) == ["message: expected an object, got null"]
    assert validate("pose", {}) == [
        "unknown message kind 'pose'; expected one of state, setpoint, mission, event"
    ]


_NUMBER_FIELDS = [f for f in FIELDS["state"] if f.type is FieldType.NUMBER]


@given(
    values=st.lists(
        st.one_of(st.none(), st.floats(allow_nan=False, allow_infinity=False, width=64)),
        min_size=len(_NUMBER_FIELDS),
        max_size=len(_NUMBER_FIELDS),
    ),
    broken=st.sampled_from(_NUMBER_FIELDS),
    bad=st.sampled_from(["1", [], {}, True, math.nan]),
)
def test_any_finite_state_conforms_and_one_bad_value_is_the_only_problem(
    values: list[float | None], broken: telemetry_schema.Field, bad: object
) -> None:
    message = state_message()
    for field, value in zip(_NUMBER_FIELDS, values, strict=True):
        message[field.name] = value if value is not None or field.nullable else 0.0
    assert validate("state", message) == []
    message = copy.deepcopy(message)
    message[broken.name] = bad
    problems = validate("state", message)
    assert len(problems) == 1
    assert problems[0].startswith(f"{broken.name}: ")


def test_the_documentation_carries_the_schema_tables_verbatim() -> None:
    text = DOCS.read_text(encoding="utf-8")
    assert telemetry_schema.schema_markdown() in text
    assert f"schema_version` is {SCHEMA_VERSION}" in text


def test_the_last_state_sample_carries_why_the_service_stopped_and_its_counters() -> None:
    final = state_message(
        state="stopped",
        stop_reason="SIGTERM",
        last_fault="no pose for 0.50 s",
        counters={"poses_used": 1200, "setpoints_sent": 1300, "faults": 1.0},
    )
    assert validate("state", final) == []
    assert validate("state", {**final, "last_fault": None}) == []  # never faulted
    assert validate("state", state_message()) == []  # only the last sample has them
    bad = {
        "counters": [1, 2],
        "stop_reason": 15,
    }
    problems = validate("state", state_message(**bad))
    assert problems == [
        "stop_reason: expected a string, got a number",
        "counters: expected an object, got an array",
    ]
    for counters, problem in (
        ({"faults": -1}, "counters: faults: must be at least 0, got -1"),
        ({"faults": 1.5}, "counters: faults: expected an integer, got a number 1.5"),
        ({"Faults": 1}, "counters: 'Faults': names must be lower-case snake_case"),
        ({"faults": True}, "counters: faults: expected an integer, got a boolean True"),
    ):
        assert validate("state", state_message(counters=counters)) == [problem]
