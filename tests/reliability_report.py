"""Write RELIABILITY.md from the reliability cases and the figures the last test run recorded.

    .venv/bin/pytest tests/test_reliability_*.py -p no:randomly   # records the figures
    .venv/bin/python tests/reliability_report.py                  # writes RELIABILITY.md

The figures are read from `.pytest_cache/d/reliability/<key>.json` (see
`reliability_cases.record`); a case without one is written as not measured, which
`tests/test_reliability_table.py` refuses, so the file in the tree always carries a figure
for every case. Needs nothing of the `guidance` package.
"""

from __future__ import annotations

import datetime
import json
import re
import sys
from pathlib import Path

from reliability_cases import CASES, FIGURES_DIR, TIER_CASES

ROOT = Path(__file__).resolve().parent.parent
REPORT = ROOT / "RELIABILITY.md"
FIGURES = ROOT / ".pytest_cache" / "d" / FIGURES_DIR
NOT_MEASURED = "(not measured)"
_UNESCAPED_PIPE = re.compile(r"(?<!\\)\|")
HEADER = ("Case", "Behaviour promised", "Figure measured", "Test")
TIER_FIGURES = ROOT / "out" / "ardusub" / "figures.jsonl"
TIER_HEADER = ("Case (real ArduSub SITL)", "Behaviour promised", "Figure measured", "Test")
TIER_INTRO = """
## On the real autopilot

The faults the service cannot see (the companion itself dies, hangs or stops) and the
autopilot's own (a lossy or cut link, a lost GPS, a restart), measured on ArduPilot's own
ArduSub SITL (4.7.0-dev, frame vectored) by the real-autopilot tier, `make test-ardusub`:
the service as its own process on the shipped configuration, the pilot on the SITL's
SERIAL2, the fault proxy (`sitl/faultproxy.py`, frames of the SITL's TCP stream as
datagrams) on SERIAL1 where the link is at fault; the autopilot's own LOCAL_POSITION_NED is
the ground truth. Each figure is the line its test printed in the last tier run
(out/ardusub/figures.jsonl), which this file is regenerated from with

    make test-ardusub                                    # writes out/ardusub/figures.jsonl
    .venv/bin/python tests/reliability_report.py        # rewrites this file

"""

INTRO = """# Reliability: faults, hostile input and signing

What the guidance service promises when the link, the autopilot or its input misbehave
and what was measured. Every row is an automated test: the stub and the service
run as processes over real UDP on loopback, the fault proxy (`sitl/faultproxy.py`, seeded)
between them where the link is at fault, and the stub's own setpoint and track logs are the
ground truth. The stub runs at 4x real time; times are wall-clock at the stub unless said.

Figures measured on this machine ({machine}), {date}, with

    .venv/bin/pytest tests/test_reliability_*.py -s     # -s prints each figure as it is measured
    .venv/bin/python tests/reliability_report.py        # rewrites this file from them

`tests/test_reliability_table.py` checks that this table lists exactly the cases of
`tests/reliability_cases.py`, with their promises and tests, each with a figure.
"""

NOTES = """
## Findings

Fixed while building these cases (the tests named fail with the old code):

- **A datagram of garbage could swallow the next real frames.** pymavlink keeps a frame cut
  short at the end of a datagram and completes it with the next datagram's bytes, so a
  garbage datagram ending in `0xFD` and a large length ate up to 267 bytes of real traffic:
  under the garbage case the control loop fell to about half its rate (109 setpoints/s
  against 193). A UDP `Link` now starts every datagram afresh (a frame never spans
  datagrams) and counts the cut frame as bad.
  (`test_garbage_is_counted_and_the_loop_keeps_its_rate`,
  `tests/test_signing.py::test_a_frame_cut_short_at_a_datagram_end_does_not_swallow_the_next`)
- **Garbage or an unsigned frame redirected a listening link's replies.** A `udpin:` link
  replied to whoever sent last, whatever it sent: a forger sending anything to the
  service's port took its setpoints. It now replies to the last sender of a valid (with
  signing: authenticated) message.
  (`tests/test_signing.py::test_a_listening_link_replies_only_to_senders_of_valid_messages`)
- **pymavlink believes a signed frame's timestamp before checking its signature.** One
  forged or bit-flipped frame with a large timestamp made every genuine frame after it look
  like a replay: the link stayed dead. `guidance.link.signing.SignatureChecker` checks the
  signature first, as the MAVLink C library does.
  (`tests/test_signing.py::test_a_forged_timestamp_cannot_block_the_genuine_stream` shows both)
- **A timestamp going back by seconds left the last command in force.** The service took it
  for an autopilot restart, forgot the EKF origin and went to `waiting_for_mission`, which
  sends nothing: the vehicle kept its last surge and yaw rate until the origin came back.
  Engaged in GUIDED and armed, it now stays in `fault` (zero) until then.
  (`test_hostile_pose_values`, "time 5 s back")
- **A pose timestamp jumping ahead ended the mission.** One LOCAL_POSITION_NED 1000 s ahead
  moved the reference to the last waypoint and tripped `done_timeout_s`: the vehicle
  abandoned the mission and was held at its last waypoint. A position more than 1 s ahead
  of the last one is now used only once the next one confirms the new time.
  (`test_hostile_pose_values`, "time 1000 s ahead")

Open (not the service's to fix, or not fixed here):

- During a link cut the vehicle flies its last command: ArduSub zeroes a velocity target
  after 3 s but keeps a yaw rate until told otherwise (the link-cut row measures the turn).
  Only the autopilot can bound this (a companion-heartbeat failsafe; ArduSub's GCS failsafe
  watches system 255 only).
- With `target_system = 0` the service locks onto the first ArduPilot vehicle it hears: on a
  link shared by two vehicles, set `target_system`. After the lock, others are ignored and
  counted (the second-vehicle row).
- Without signing any process that can reach the service's port can steer it (the
  signing-off row). Signing is off by default (`[autopilot] signing_key_file`).
- An ATTITUDE timestamp jumping ahead is taken for an autopilot restart (zero, streams and
  mission re-requested, tracking again: safe, but without signing a forged frame can cause
  it); only positions are held back until confirmed. Both checks belong in
  `guidance.protocol.pose` (the service does the forward-jump check itself).
- A pose far from the last one but within `max_pose_range_m` is used as it comes (the
  "x = 9 km" case): the commands stay within limits, but the service has no jump check on
  positions.

## Nothing lost

A telemetry recorder (`guidance record`) that dies, fills its disk or stalls loses nothing it
wrote and costs the service nothing; the service, however it stops, says why and what it had
done. The stub (at 4x), the service and the recorder run as processes over real UDP and zenoh
on loopback; the stub's setpoint log is the ground truth. Measured 2026-12-18 00:25 UTC on the
machine above, with

    .venv/bin/pytest tests/test_recording_faults.py tests/test_service_stop.py -s

- **Recorder killed (SIGKILL) mid-flight**, after 50, 333 and 1000 lines: every complete line
  is JSON (57, 333 and 1007 of them); only a line being written can be cut, and reading the
  recording back skips it and says so. Lines are written whole, each batch of samples in one
  unbuffered write.
  (`tests/test_recording_faults.py::test_a_recorder_killed_at_any_moment_leaves_only_whole_lines`)
- **Disk full.** Under a 100 kB file-size limit (RLIMIT_FSIZE in the recorder's process,
  SIGXFSZ ignored) the recorder stopped 1.3 s after it started with exit 1 and one line,
  `guidance record: FILE: cannot write: File too large; recording stopped after 241 samples
  (the file keeps every whole line written)`, and no traceback; the file was cut back to its
  last whole line (242 lines, 99 757 bytes, all JSON). The service flew on: largest gap 7 ms
  between the setpoints the stub received, no fault. On a 64 kB tmpfs (mounted by hand, as
  root) the same, with `No space left on device`.
  (`tests/test_recording_faults.py::test_a_full_disk_stops_the_recorder_cleanly_and_the_service_flies_on`)
- **Recorder stopped (SIGSTOP) for 10 s**, with small socket buffers so that it congests
  within the test: the stub received 1805-1820 setpoints meanwhile, largest gap 27-35 ms (the
  service re-sends at least every 50 ms); the recorder, once resumed, had missed 1809-1822 of
  about 2170 setpoint messages (gaps in `seq`): zenoh drops for it (`CongestionControl.DROP`),
  the service never waits (two runs, 2026-12-21; a 6 s stop overflowed the buffers in most
  runs but not in every one).
  (`tests/test_recording_faults.py::test_the_service_never_waits_for_a_stopped_recorder`)
- **How the service stops.** Its last log line, whatever stops it, for example (one line,
  wrapped here)

      guidance stopped: reason="SIGTERM" poses=253 setpoints=221 faults=1
        last_fault="no pose for 0.40 s" zero_sent=true counters {"bad_frames": 0, ...}

  and its last telemetry state sample (state `stopped`, with `stop_reason`, `last_fault` and
  `counters`) says the same (docs/telemetry.md). SIGTERM and SIGINT: exit 0; the setpoints it
  counted are exactly those the stub received, its faults those it logged. A crash in the
  control loop (rehearsed with `guidance run --debug-crash-signal` and SIGUSR2: the link task
  raises): traceback logged, zero left on the wire (the stub's last three setpoints), exit 1
  (systemd's `Restart=on-failure` restarts it), `reason="crash in the link task:
  DebugCrashError: ..."`. The link lost for good (the stub gone) does not stop it: it
  commands zero in `fault` and waits for the autopilot; stopped, it reports that fault. A
  configuration error: exit 2 and the final line with the error (no telemetry: no zenoh
  session is opened before the configuration is read). (`tests/test_service_stop.py`)

Fixed while building these cases:

- **A full disk left the recorder running and writing nothing.** The write error ended its
  writing task unreported; the recorder ran on until stopped, then printed a traceback of
  chained `OSError: File too large` (the write, and again closing the file), and the file
  ended mid-line.
  (`test_a_full_disk_stops_the_recorder_cleanly_and_the_service_flies_on`)
- **A payload with `NaN` ended the recorder.** Python's json reads `NaN`, which a line of
  strict JSON cannot hold: the recorder died with a traceback at that sample. Such a payload
  is now not JSON and recorded as its text.
  (`tests/test_telemetry_tools.py::test_a_payload_that_is_not_strict_json_is_recorded_as_its_text`)
- **A crash in the control loop left a half-dead service.** An exception in the link task
  ended that task unreported: nothing read the link any more, the pose timer commanded zero
  for ever, and only the systemd watchdog, where there is one, ended it. The service now
  catches an exception in any of its tasks and timers, commands zero, logs it and exits 1.
  (`test_a_crash_in_the_control_loop_commands_zero_reports_and_exits_1`)
- The service's last two lines (`stopped (zero setpoint sent: ...)`, `counters {...}`) are
  now the one final line above, with a `faults` counter and the last fault's reason, written
  on a configuration error too.

## Long soak

The service flying a 200-waypoint lawn-mower survey (100 lanes of 10 m, 2 m apart) over and
over against the stub's identified ArduSub vehicle at 12x, for 6 h of simulated time, on the
shipped configuration (the extended controller, 50 Hz poses), telemetry on and a `guidance
record` process subscribed. The pilot (a ground station on the stub's other port) engaged
once; whenever the service reported the survey done it uploaded it flown the other way. Every
10 simulated minutes the script read the service's RSS (/proc/PID/status) and open file
descriptors (/proc/PID/fd); the stub's setpoint log gave what reached the vehicle. Measured
2026-12-17 23:52-00:22 UTC on the machine above, with other work running beside it (load
average 0.9-1.7), with

    nice -n 19 .venv/bin/python benchmarks/soak.py      # 6 h simulated at 12x: 30 min wall

![Service RSS and open file descriptors over a 6 h simulated soak](docs/soak.png)

- 6.0 h simulated in 30.0 min of wall time, 8 surveys flown (1 600 waypoints), 1 075 465 poses
  used.
- **Memory:** RSS 54.0 MB at the start, 72.3 MB from 0.84 h on, 72.3 MB at the end (peak the
  same): growth after the 1 h warm-up **0.000 MB per hour** (target <= 1 MB/h), per simulated
  and per wall hour. The two steps are start-up (54.0 to 62.5 MB in the first 10 minutes) and
  zenoh's shared memory, once: the second step (+9.8 MB and one descriptor in the service,
  +19.4 MB and two in the recorder) came at 0.67 h, when the first re-uploaded mission (200
  waypoints, a message of about 20 kB) was published; zenoh 1.x sends messages over 3 kB to a
  peer on the same machine through a 16 MiB shared-memory pool in /dev/shm, on by default
  (a quick run whose mission message is under 3 kB has no such step).
- **File descriptors:** 27, then 28 from that step on; **no growth** after warm-up.
- **Every setpoint reached the vehicle:** 1 069 438 sent by the service (its final line), 1 069
  438 received by the stub.
- **Setpoint gaps at the stub:** about 30 000 setpoints every 10 simulated minutes (50 Hz,
  one per pose); in half the 10-minute rows the largest gap between two moving setpoints was
  under 90 ms simulated (7.4 ms of wall time). The largest gap was 2.71 s simulated (227 ms
  wall, at 2.69 h), 1.66 s (138 ms wall) between two moving setpoints. Holding at the end of
  a survey the service re-sends every 45 ms of wall time, 0.55 s simulated at 12x. The
  largest gaps are stalls of the shared two-core machine magnified 12 times: three of them
  (at 0.86, 1.45 and 2.69 h, 1.0-2.3 s simulated between two poses) tripped the service's
  forward time-jump check (a pose dropped until the next confirmed it; `poses_rejected` 3),
  which a vehicle at 1x would see only after a stall of a second.
- **The recording:** 1 087 436 lines, every one JSON, none invalid; no setpoint message missed
  within it (no gap in `seq`); its last state sample `stopped` (SIGTERM) with the same
  counters as the service's final line.
- Simulated time is what the controller and the autopilot see; the service's own timers
  (re-sends, supervision at 10 Hz, mission polls every 2 s: 837 downloads of the 200-item
  mission, state telemetry at 10 Hz) run on its wall clock, so this soak covers 30 minutes of
  those.

Re-run 2026-12-20 21:15-21:45 UTC with the same command on the stopping-target default and
the stub's shaping vehicle (nothing else running): 6.0 h simulated in 30.0 min, 8 surveys;
service RSS 53.1 MB at the start, 73.1 MB after the warm-up and at the end (**0.000 MB per
hour**), descriptors 28 throughout after warm-up; **977 465 setpoints sent and 977 465
received**; the largest gap 5.53 s simulated (461 ms wall, at 2.69 h, a stall of the
machine magnified 12 times), otherwise under 0.6 s simulated per 10-minute row; the
recording 995 462 lines, every one JSON, no `seq` gap, its last state `stopped` (SIGTERM)
with the service's counters. The figure above is the 2026-12-17 run.

Open, from the soak:

- A finished mission cannot be flown again as it is: re-engaging (GUIDED again, or disarm
  and arm) holds the vehicle at its last waypoint, and the same mission uploaded again is
  taken for the 2 s poll's re-download and ignored. A pilot must upload a different mission;
  the soak flies the survey back the other way.

Changed since these soak runs (not yet soaked again): the project's zenoh sessions run with
shared memory off (`transport/shared_memory/enabled = false` in `guidance.telemetry.session`;
the segment was the step above, 16 MiB of /dev/shm and about 16 MB of the service's RSS);
setpoints reach telemetry in batches, one message with each state sample (so the recording
has about a tenth of the lines); a mission poll compares the item count and 8 items with
the mission held instead of downloading all 200 items.
"""


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def load_figures(directory: Path = FIGURES) -> dict[str, dict[str, object]]:
    figures: dict[str, dict[str, object]] = {}
    for case in CASES:
        path = directory / f"{case.key}.json"
        if path.exists():
            figures[case.key] = json.loads(path.read_text())
    return figures


def load_tier_figures(path: Path = TIER_FIGURES) -> dict[str, str]:
    """The last figures each tier test printed, as one line per test; for a case with none
    in `path` (the tier did not run here), the figure already in RELIABILITY.md."""
    figures = tier_figures_in_report(REPORT.read_text() if REPORT.exists() else "")
    if path.exists():
        for line in path.read_text().splitlines():
            record = json.loads(line)
            name = str(record.pop("test"))
            figures[name] = "; ".join(f"{key} {value}" for key, value in record.items())
    return figures


def tier_figures_in_report(text: str) -> dict[str, str]:
    """Figures of the tier table of a rendered report, by the case's figures key."""
    _, found, tier = text.partition("| " + " | ".join(TIER_HEADER) + " |")
    if not found:
        return {}
    by_case = {case.case: case.figures_key for case in TIER_CASES}
    figures: dict[str, str] = {}
    for line in tier.splitlines():
        cells = [c.strip().replace("\\|", "|") for c in _UNESCAPED_PIPE.split(line)[1:-1]]
        if len(cells) == len(TIER_HEADER) and cells[0] in by_case and cells[2] != NOT_MEASURED:
            figures[by_case[cells[0]]] = cells[2]
    return figures


def render(
    figures: dict[str, dict[str, object]], tier_figures: dict[str, str] | None = None
) -> str:
    machines = sorted({str(f["machine"]) for f in figures.values()}) or ["unknown"]
    stamps = [float(str(f["measured_unix_s"])) for f in figures.values()]
    date = (
        datetime.datetime.fromtimestamp(max(stamps), datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
        if stamps
        else "never"
    )
    lines = [INTRO.format(machine="; ".join(machines), date=date)]
    lines.append("| " + " | ".join(HEADER) + " |")
    lines.append("|" + "---|" * len(HEADER))
    for case in CASES:
        figure = str(figures.get(case.key, {}).get("figure", NOT_MEASURED))
        cells = (case.case, case.promise, figure, f"`{case.test}`")
        lines.append("| " + " | ".join(_cell(c) for c in cells) + " |")
    lines.append(TIER_INTRO)
    lines.append("| " + " | ".join(TIER_HEADER) + " |")
    lines.append("|" + "---|" * len(TIER_HEADER))
    for tier_case in TIER_CASES:
        figure = (tier_figures or {}).get(tier_case.figures_key, NOT_MEASURED)
        cells = (tier_case.case, tier_case.promise, figure, f"`{tier_case.test}`")
        lines.append("| " + " | ".join(_cell(c) for c in cells) + " |")
    return "\n".join(lines) + "\n" + NOTES


def main() -> int:
    figures = load_figures()
    tier_figures = load_tier_figures()
    missing = [case.key for case in CASES if case.key not in figures]
    missing += [case.figures_key for case in TIER_CASES if case.figures_key not in tier_figures]
    REPORT.write_text(render(figures, tier_figures))
    print(f"wrote {REPORT} ({len(figures)} of {len(CASES)} figures)")
    if missing:
        print(f"not measured: {', '.join(missing)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
