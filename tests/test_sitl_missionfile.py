"""QGroundControl .plan and QGC WPL 110 .waypoints files: read, checked like an upload."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from sitl.mission_files import MissionFileError, read_mission_file

WAYPOINTS = """QGC WPL 110
0\t1\t0\t16\t0\t0\t0\t0\t-35.363262\t149.165237\t584.090000\t1
1\t0\t3\t16\t5.000000\t0.000000\t0.000000\t0.000000\t-35.361354\t149.163058\t-2.000000\t1
2\t0\t3\t16\t0.000000\t0.000000\t0.000000\t0.000000\t-35.364114\t149.163452\t-3.000000\t1
3\t0\t0\t177\t1.000000\t2.000000\t0.000000\t0.000000\t0.000000\t0.000000\t0.000000\t1
"""


def plan(items: list[Any], home: list[float] | None = None) -> dict[str, Any]:
    return {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "QGroundControl",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "rallyPoints": {"points": [], "version": 2},
        "mission": {
            "version": 2,
            "firmwareType": 3,
            "vehicleType": 12,
            "cruiseSpeed": 1,
            "hoverSpeed": 1,
            "items": items,
            "plannedHomePosition": home or [-35.363262, 149.165237, 584.09],
        },
    }


def simple(command: int, frame: int, params: list[Any], **extra: Any) -> dict[str, Any]:
    return {"type": "SimpleItem", "command": command, "frame": frame, "params": params,
            "autoContinue": True, "doJumpId": 1, **extra}  # fmt: skip


def write(tmp_path: Path, name: str, content: Any) -> Path:
    path = tmp_path / name
    path.write_text(content if isinstance(content, str) else json.dumps(content))
    return path


def test_waypoints_file_gives_home_and_items_as_the_vehicle_stores_them(tmp_path: Path) -> None:
    mission = read_mission_file(write(tmp_path, "m.waypoints", WAYPOINTS))
    assert mission.home is not None and mission.home.alt_m == pytest.approx(584.09)
    assert [i.command for i in mission.items] == [16, 16, 177]
    first = mission.items[0]
    assert (first.frame, first.param1, first.lat_e7, first.lon_e7, first.alt_m) == (
        3, 5.0, -353613540, 1491630580, -2.0,
    )  # fmt: skip
    assert (mission.items[2].param1, mission.items[2].param2) == (1.0, 2.0)


def test_plan_file_with_qgc_nulls(tmp_path: Path) -> None:
    items = [
        simple(16, 3, [0, 0, 0, None, -35.3612, 149.1631, -1.5]),
        simple(16, 6, [3, 0, 0, None, -35.3613, 149.1632, -2.0]),
    ]
    mission = read_mission_file(write(tmp_path, "m.plan", plan(items)))
    assert [i.frame for i in mission.items] == [3, 3]
    assert mission.items[1].param1 == 3.0
    assert mission.items[0].lat_e7 == -353612000
    assert mission.home is not None and mission.home.lat_deg == pytest.approx(-35.363262)


@pytest.mark.parametrize(
    ("content", "where", "problem"),
    [
        ("{not json", "", "not valid JSON"),
        ({"fileType": "Geofence"}, "fileType", "not a QGroundControl plan"),
        (plan([{"type": "ComplexItem", "complexItemType": "survey"}]), "items[0]", "survey"),
        (plan([simple(16, 3, [0, 0, 0, 0, 95.0, 149.0, 0])]), "items[0]", "INVALID_PARAM5_X"),
        (plan([simple(16, 1, [0, 0, 0, 0, -35.0, 149.0, 0])]), "items[0]", "UNSUPPORTED_FRAME"),
        (
            plan([simple(530, 2, [0, 1, 0, 0, 0, 0, 0])]),
            "items[0]",
            "MAV_MISSION_UNSUPPORTED",
        ),
        (plan([simple(16, 3, [0, 0, 0])]), "items[0]", "7 numbers"),
        (plan([simple(16, 3, [0, 0, 0, 0, "x", 149.0, 0])]), "items[0]", "expected a number"),
        (plan([simple(177, 2, [5, 1, 0, 0, 0, 0, 0])]), "item 1", "DO_JUMP to 5"),
    ],
)
def test_bad_plan_files_name_the_item_and_the_problem(
    tmp_path: Path, content: Any, where: str, problem: str
) -> None:
    path = write(tmp_path, "bad.plan", content)
    with pytest.raises(MissionFileError) as caught:
        read_mission_file(path)
    assert str(path) in str(caught.value)
    assert where in caught.value.where
    assert problem in str(caught.value)


@pytest.mark.parametrize(
    ("content", "where", "problem"),
    [
        ("QGC WPL 100\n", "line 1", "header"),
        ("QGC WPL 110\n0 1 0 16 0 0 0 0 1 2 3\n", "line 2", "12 fields"),
        ("QGC WPL 110\n0 1 0 16 0 0 0 0 1 2 3 1\n2 0 3 16 0 0 0 0 1 2 3 1\n", "line 3", "index 2"),
        ("QGC WPL 110\n0 1 0 16 0 0 0 0 1 2 3 1\n1 0 3 16 a 0 0 0 1 2 3 1\n", "line 3", "numbers"),
        ("QGC WPL 110\n0 1 0 16 0 0 0 0 1 2 3 1\n1 0 3 16 0 0 0 0 1 200 3 1\n", "line 3", "PARAM6"),
        ("QGC WPL 110\n\n", "line 2", "home"),
    ],
)
def test_bad_waypoints_files_name_the_line_and_the_problem(
    tmp_path: Path, content: str, where: str, problem: str
) -> None:
    with pytest.raises(MissionFileError) as caught:
        read_mission_file(write(tmp_path, "bad.waypoints", content))
    assert caught.value.where == where
    assert problem in caught.value.problem


def test_missing_and_unknown_files(tmp_path: Path) -> None:
    with pytest.raises(MissionFileError, match="cannot read"):
        read_mission_file(tmp_path / "absent.plan")
    with pytest.raises(MissionFileError, match="unknown mission file type"):
        read_mission_file(write(tmp_path, "m.kml", "<kml/>"))
