"""Every benchmark script runs (`--quick`: tiny iteration counts) and prints its figures.

These check that the scripts work and say what they measured, not how fast anything is:
speed is measured by `make bench`, never asserted in a test. Each script runs as its own
process with real sockets, processes and zenoh sessions, as `make bench` runs it.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from guidance.config.scenario import SCENARIO_NAMES
from guidance.control.factory import CONTROLLER_NAMES
from guidance.protocol.mission_client import DOWNLOAD_WINDOW

BENCH_DIR = Path(__file__).resolve().parent.parent / "benchmarks"
NUMBER = r"[0-9]+(?:\.[0-9]+)?"
FIGURE = rf"median +{NUMBER} (?:us|ms)  p99 +{NUMBER} (?:us|ms)  \(n (?P<n>[0-9]+)\)"
TIMEOUT_S = 240.0  # generous: other suites share the two cores


def run_quick(script: str) -> str:
    result = subprocess.run(
        [sys.executable, str(BENCH_DIR / script), "--quick"],
        cwd=BENCH_DIR.parent, capture_output=True, text=True, timeout=TIMEOUT_S, check=False,
    )  # fmt: skip
    assert result.returncode == 0, f"{script} failed:\n{result.stdout}\n{result.stderr}"
    return result.stdout


def figures(output: str, label: str) -> list[int]:
    """The sample counts of every `median ... p99 ... (n N)` figure on lines with `label`."""
    counts = []
    for line in output.splitlines():
        if label in line:
            match = re.search(FIGURE, line)
            assert match, f"no median/p99 figure on {line!r}"
            counts.append(int(match["n"]))
    assert counts, f"no line with {label!r} in:\n{output}"
    return counts


def test_controller_cost_times_both_controllers_and_the_layer() -> None:
    output = run_quick("controller_cost.py")
    for label in ("shunting layer alone", "smc controller step", "bio controller step"):
        assert figures(output, label) == [900]  # 3 runs of 300 steps


def test_pose_latency_answers_every_peer_at_cadence_and_back_to_back() -> None:
    output = run_quick("pose_latency.py")
    cadence, warm = output.split("back to back (warm)")
    cadence, sizes = cadence.split("the same, the service on missions")
    sizes = sizes.split("\n", 1)[1]  # the rows, without the rest of the title
    floors = ("bare UDP echo", "pymavlink parse 1 + pack 1", "through guidance.link", "controller")
    for label in floors:
        assert figures(cadence, label)[0] >= 25  # 50 Hz for 1 s, most of them answered
        assert figures(warm, label)[0] >= 25  # back to back: many more in 0.3 s
    services = figures(cadence, "service, telemetry")
    assert len(services) == 4 and min(services) >= 25
    sized = figures(sizes, "waypoints")  # 4, 1000 and 10 000, beside the floors
    assert len(sized) == 3 and min(sized) >= 25 and len(figures(sizes, "echo")) == 1
    assert len(figures(warm, "service, telemetry")) == 2
    assert "x machine" in output and "x library" in output
    per_pose = re.findall(rf" ({NUMBER})/({NUMBER}) *us", cadence + sizes)
    assert len(per_pose) == 17 and all(float(a) <= float(b) for a, b in per_pose)  # median, max


def test_loop_timing_covers_both_rates_idle_and_loaded() -> None:
    output = run_quick("loop_timing.py")
    for case in (
        "20 Hz, idle:",
        "50 Hz, idle:",
        "20 Hz, one core loaded:",
        "50 Hz, one core loaded:",
    ):
        assert case in output
    assert len(figures(output, "setpoint interval")) == 4
    assert len(figures(output, "pose-to-setpoint latency")) == 4


def test_service_resources_reports_cpu_memory_and_start_up() -> None:
    output = run_quick("service_resources.py")
    match = re.search(
        rf"telemetry on \+ 1 subscriber +CPU +{NUMBER} % .* RSS +({NUMBER}) MB", output
    )
    assert match, output
    assert float(match[1]) > 10.0  # a Python process with pymavlink and zenoh loaded
    assert re.search(rf"daemon-only install +CPU +{NUMBER} % .* PSS +{NUMBER} MB", output)
    # the subscriber already running, launched beside the service, and running with a shore
    # router down
    assert figures(output, "autopilot HEARTBEAT -> first setpoint") == [1, 1, 1]
    assert "a shore router to connect to down:" in output
    assert figures(output, "the floor: the standard library the daemon imports") == [1]
    imports = re.findall(rf"^ +({NUMBER}) ms  (\S+)", output.split("slowest imports")[1], re.M)
    assert len(imports) == 13 and imports[0][1] == "(all"  # the total, then the slowest 12


def test_mission_download_compares_both_windows_with_mavsdk() -> None:
    output = run_quick("mission_vs_mavsdk.py")
    for label in ("ours, window 1", f"ours, window {DOWNLOAD_WINDOW}", "MAVSDK MissionRaw"):
        assert figures(output, label) == [1, 1]  # 10 and 100 waypoints, one round each
    assert len(re.findall(rf"  / MAVSDK {NUMBER}$", output, re.MULTILINE)) == 4
    fits = re.findall(rf"^ +(.+?) +per item +-?{NUMBER} ms  fixed +-?{NUMBER} ms$", output, re.M)
    assert fits == ["this client, window 1", f"this client, window {DOWNLOAD_WINDOW}", "MAVSDK"]
    assert "from the real ArduSub SITL: skipped (--quick)" in output


def test_simulation_speed_in_process_and_through_mavlink() -> None:
    output = run_quick("simulation_speed.py")
    cases = len(SCENARIO_NAMES) * len(CONTROLLER_NAMES) * 2  # two control steps each
    assert len(re.findall(rf"{NUMBER}x real time \(median run", output)) == cases
    assert re.search(r"8x +[0-9.]+x real time, mission +[0-9.]+ s .* reference", output), output
    assert "highest speedup with the same result: polyline 8x" in output


@pytest.mark.parametrize("flag", ["--bogus", "--only nothing"])
def test_run_all_rejects_bad_arguments(flag: str) -> None:
    result = subprocess.run(
        [sys.executable, str(BENCH_DIR / "run_all.py"), *flag.split()],
        capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip
    assert result.returncode == 2
    assert "usage:" in result.stderr


def test_soak_reports_resources_gaps_and_that_every_setpoint_arrived(tmp_path: Path) -> None:
    result = subprocess.run(
        [sys.executable, str(BENCH_DIR / "soak.py"), "--quick", "--out", str(tmp_path)],
        cwd=BENCH_DIR.parent, capture_output=True, text=True, timeout=TIMEOUT_S, check=False,
    )  # fmt: skip
    assert result.returncode == 0, f"soak.py failed:\n{result.stdout}\n{result.stderr}"
    rows = [
        line for line in result.stdout.splitlines() if re.match(rf"^ +{NUMBER} +{NUMBER} ", line)
    ]
    assert len(rows) >= 4, result.stdout  # a row every 0.5 simulated min of 3
    summary = json.loads((tmp_path / "soak.json").read_text())["summary"]
    assert summary["setpoints_sent"] == summary["setpoints_received"] > 1000
    assert summary["missions_done"] >= 1  # the survey was flown again after it was done
    # state and setpoint batches at 10 Hz each for 15 s of wall time
    assert summary["recording_bad_lines"] == [] and summary["recording_lines"] > 200
    assert summary["recording_last_state"]["state"] == "stopped"
    assert summary["fds_after_warmup_min"] > 0 and summary["rss_mb_end"] > 10.0
    assert "all reached the vehicle" in result.stdout
    assert (tmp_path / "soak.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not (tmp_path / "recording.jsonl").exists()  # removed unless --keep-logs


def test_fleet_reports_cpu_delivery_and_latency_per_size_and_leaves_no_process(
    tmp_path: Path,
) -> None:
    figure = tmp_path / "fleet.png"
    result = subprocess.run(
        [sys.executable, str(BENCH_DIR / "fleet.py"), "--quick", "--plot", str(figure)],
        cwd=BENCH_DIR.parent, capture_output=True, text=True, timeout=TIMEOUT_S, check=False,
    )  # fmt: skip
    output = result.stdout
    assert result.returncode == 0, f"fleet.py failed:\n{output}\n{result.stderr}"
    rows = re.findall(rf"^ +([0-9]+)(?: +(?:{NUMBER}|nan)){{15}}$", output, re.MULTILINE)
    assert rows == ["1", "2"], output  # one table row per fleet size
    assert len(figures(output, "end-to-end latency at the recorder")) == 2
    for received, expected in re.findall(r"delivered ([0-9]+)/([0-9]+)", output):
        assert int(expected) > 0 and int(received) > 0
    assert re.search(r"the machine (runs out at N = [12]|did not run out up to N = 2)", output)
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    match = re.search(r"router \((?P<router>\S+)\).* files in (?P<workdir>\S+)$", output, re.M)
    assert match, output
    assert "stopped every process of the fleet\n" in output
    assert not Path(match["workdir"]).exists()
    leftovers = []
    for cmdline in Path("/proc").glob("[0-9]*/cmdline"):
        try:
            text = cmdline.read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue  # it exited meanwhile
        if match["workdir"] in text or f"{match['router']} " in text:
            leftovers.append(text)
    assert not leftovers, leftovers
