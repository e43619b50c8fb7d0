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
import sys
from pathlib import Path

from reliability_cases import CASES, FIGURES_DIR

ROOT = Path(__file__).resolve().parent.parent
REPORT = ROOT / "RELIABILITY.md"
FIGURES = ROOT / ".pytest_cache" / "d" / FIGURES_DIR
NOT_MEASURED = "(not measured)"
HEADER = ("Case", "Behaviour promised", "Figure measured", "Test")

INTRO = """# Reliability: faults, hostile input and signing

What the guidance service promises when the link, the autopilot or its input misbehave
(issue 7), and what was measured. Every row is an automated test: the stub and the service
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
  like a replay: the link stayed dead. `guidance.signing.SignatureChecker` checks the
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
  `guidance.pose_input` (the service does the forward-jump check for now).
- A pose far from the last one but within `max_pose_range_m` is used as it comes (the
  "x = 9 km" case): the commands stay within limits, but the service has no jump check on
  positions.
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


def render(figures: dict[str, dict[str, object]]) -> str:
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
    return "\n".join(lines) + "\n" + NOTES


def main() -> int:
    figures = load_figures()
    missing = [case.key for case in CASES if case.key not in figures]
    REPORT.write_text(render(figures))
    print(f"wrote {REPORT} ({len(figures)} of {len(CASES)} figures)")
    if missing:
        print(f"not measured: {', '.join(missing)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
