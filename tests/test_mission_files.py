"""The mission file formats (`guidance.protocol.mission_files`): QGroundControl .plan fixtures
as QGroundControl writes them, WPL 110 .waypoints, written and read back, and every refusal
naming the file, the item and the reason."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path
from typing import Any

import pytest

from guidance.link import mavlink_dialect as m
from guidance.protocol.ardupilot_mission import ItemFields, stored_difference
from guidance.protocol.mission_files import (
    MissionFile,
    MissionFileError,
    format_plan,
    format_waypoints,
    parse_plan,
    parse_waypoints,
    read_mission_file,
)

MISSIONS = Path(__file__).parent / "data" / "missions"
SURVEY_PLAN = MISSIONS / "survey_simple.plan"


def plan_document(name: str) -> dict[str, Any]:
    document: dict[str, Any] = json.loads((MISSIONS / name).read_text())
    return document


def same_as_stored(a: MissionFile, b: MissionFile) -> list[str]:
    assert len(a.items) == len(b.items)
    return [
        f"seq {x.seq}: {d}"
        for x, y in zip(a.items, b.items, strict=True)
        if (
            d := stored_difference(ItemFields.from_mission_item(x), ItemFields.from_mission_item(y))
        )
    ]


def test_the_exported_survey_loads_with_its_speed_and_camera_commands() -> None:
    mission = read_mission_file(SURVEY_PLAN)
    commands = [item.command for item in mission.items]
    assert commands.count(m.MAV_CMD_NAV_WAYPOINT) == 9
    assert commands.count(m.MAV_CMD_DO_SET_CAM_TRIGG_DIST) == 8
    assert commands[0] == m.MAV_CMD_DO_CHANGE_SPEED and mission.items[0].param2 == 0.5
    assert m.MAV_CMD_IMAGE_START_CAPTURE in commands
    assert [item.seq for item in mission.items] == list(range(1, len(mission.items) + 1))
    first = mission.items[1]
    assert (first.frame, first.x, first.y, first.z) == (3, -353632000, 1491652000, -2.0)
    assert math.isnan(first.param4)  # QGroundControl's null yaw: allowed for a waypoint
    jump = mission.items[-1]
    assert (jump.command, jump.param1, jump.param2) == (m.MAV_CMD_DO_JUMP, 2.0, 1.0)
    assert mission.home is not None and mission.home.alt_m == pytest.approx(584.09)
    assert mission.notes == ()


def test_the_waypoints_fixture_is_the_same_mission() -> None:
    plan = read_mission_file(SURVEY_PLAN)
    waypoints = read_mission_file(MISSIONS / "survey_simple.waypoints")
    assert same_as_stored(plan, waypoints) == []
    assert waypoints.home == plan.home


def test_every_altitude_mode_loads_in_its_frame() -> None:
    mission = read_mission_file(MISSIONS / "altitude_modes.plan")
    assert [(item.frame, item.z) for item in mission.items] == [
        (3, -1.5), (0, 581.5), (0, 579.0), (10, 2.0), (6, -2.5),
    ]  # fmt: skip
    assert mission.notes == (
        "the plan's geofence is not part of the mission and is not transferred",
    )


@pytest.mark.parametrize("name", ["survey_simple.plan", "altitude_modes.plan"])
def test_plan_and_waypoints_round_trip(name: str) -> None:
    mission = read_mission_file(MISSIONS / name)
    for text, parse in (
        (format_plan(mission), parse_plan),
        (format_waypoints(mission), parse_waypoints),
    ):
        again = parse(text, "written")
        assert again.home == mission.home
        assert same_as_stored(mission, again) == []
        assert [i.frame for i in again.items] == [i.frame for i in mission.items]
        # Written twice, the same text: nothing is lost in a second round.
        assert (format_plan if parse is parse_plan else format_waypoints)(again) == text


def test_the_written_plan_is_a_qgroundcontrol_plan() -> None:
    document = json.loads(format_plan(read_mission_file(MISSIONS / "altitude_modes.plan")))
    assert document["fileType"] == "Plan" and document["mission"]["vehicleType"] == 12
    items = document["mission"]["items"]
    assert [i["AltitudeMode"] for i in items] == [1, 2, 2, 4, 1]
    assert items[0]["params"][3] is None  # NaN is null, as QGroundControl writes it
    assert all(i["type"] == "SimpleItem" and i["doJumpId"] == n for n, i in enumerate(items, 1))


def refused(tmp_path: Path, document: dict[str, Any], name: str = "bad.plan") -> MissionFileError:
    path = tmp_path / name
    path.write_text(json.dumps(document))
    with pytest.raises(MissionFileError) as caught:
        read_mission_file(path)
    assert str(path) in str(caught.value)
    return caught.value


def test_a_complex_item_is_refused_saying_how_to_export_it(tmp_path: Path) -> None:
    error = refused(tmp_path, plan_document("complex_survey.plan"))
    assert error.where == "mission.items[1] (item 2)"
    assert "'survey' is a complex item" in error.problem
    assert "export it as simple items" in error.problem


def survey_with(index: int, **changes: Any) -> dict[str, Any]:
    document = copy.deepcopy(plan_document("survey_simple.plan"))
    document["mission"]["items"][index].update(changes)
    return document


def modes_with(index: int, **changes: Any) -> dict[str, Any]:
    document = copy.deepcopy(plan_document("altitude_modes.plan"))
    document["mission"]["items"][index].update(changes)
    return document


@pytest.mark.parametrize(
    ("document", "where", "reason"),
    [
        (
            survey_with(2, command=530),  # SET_CAMERA_MODE, which QGroundControl may add
            "mission.items[2] (item 3)",
            "MAV_CMD_SET_CAMERA_MODE (530) refused as ArduSub refuses it (MAV_MISSION_UNSUPPORTED",
        ),
        (
            survey_with(0, params=[1, 0.5, -1, None, 0, 0, 0]),  # NaN only a waypoint may have
            "mission.items[0] (item 1)",
            "MAV_MISSION_INVALID_PARAM4 (9)): param4 is nan",
        ),
        (
            survey_with(1, frame=1),
            "mission.items[1] (item 2)",
            "AltitudeMode 1 (relative to home) needs frame 3 or 6, the item has 1",
        ),
        (
            survey_with(1, frame=1, AltitudeMode=None),
            "mission.items[1] (item 2)",
            "MAV_MISSION_UNSUPPORTED_FRAME (2)): frame 1: ArduSub stores a position only",
        ),
        (
            survey_with(1, params=[0, 0, 0, None, -95.0, 149.0, -2]),
            "mission.items[1] (item 2)",
            "latitude out of range",
        ),
        (
            survey_with(1, Altitude=-3),
            "mission.items[1] (item 2)",
            "Altitude -3 m but param7 -2 m",
        ),
        (
            modes_with(2, AMSLAltAboveTerrain=None),
            "mission.items[2] (item 3)",
            "AltitudeMode 3 (calculated above terrain): AMSLAltAboveTerrain is null",
        ),
        (
            modes_with(3, frame=3),
            "mission.items[3] (item 4)",
            "AltitudeMode 4 (terrain frame) needs frame 10 or 11",
        ),
        (
            survey_with(-1, params=[99, 1, 0, 0, 0, 0, 0]),
            "mission.items[20] (item 21)",
            "DO_JUMP to 99 (a doJumpId): no item of the plan has it",
        ),
    ],
)
def test_each_refusal_names_the_file_the_item_and_the_reason(
    tmp_path: Path, document: dict[str, Any], where: str, reason: str
) -> None:
    error = refused(tmp_path, document)
    assert error.where == where
    assert reason in error.problem


def test_a_jump_past_the_end_of_a_waypoints_file_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "bad.waypoints"
    text = (MISSIONS / "survey_simple.waypoints").read_text().splitlines()
    text[-1] = text[-1].replace("\t177\t2\t", "\t177\t40\t")
    path.write_text("\n".join(text) + "\n")
    with pytest.raises(MissionFileError) as caught:
        read_mission_file(path)
    assert caught.value.where == f"line {len(text)}"
    assert "DO_JUMP to 40: no such item" in caught.value.problem
    assert str(path) in str(caught.value)
