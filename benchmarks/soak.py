"""A long soak: the service flies a 200-waypoint survey over and over against the SITL stub
at a speed-up, with telemetry on and a `guidance record` process subscribed, for hours of
simulated time (6 h by default).

Every process is its own, over real UDP and zenoh on loopback:

- the stub (`python -m sitl`, the identified ArduSub vehicle, `--speedup`), its setpoint
  log the ground truth of what reached the vehicle;
- the service (`guidance run`) on the shipped configuration, but for its link, its
  telemetry endpoint and `--pose-rate-hz`;
- the recorder (`guidance record`), connected to the service's zenoh endpoint;
- the pilot, in this process, on the stub's ground-station port: it selects GUIDED and arms
  once, and whenever the service reports the mission done it uploads the survey flown the
  other way (from where the vehicle ended), as a pilot would to re-fly it. (The service
  holds a finished mission; re-arming or re-uploading the same mission does not re-fly it.)

Every `--sample-min` of simulated time it reads the service's RSS and peak RSS
(/proc/PID/status), its open file descriptors (/proc/PID/fd) and CPU time, and the
setpoints the stub received. At the end it stops the service (SIGTERM), takes the count of
setpoints the service sent from its last log line, and compares it with the stub's count;
reads the whole recording back (every line must be JSON) and counts what it lost. It prints
a table and writes soak.json and soak.png (RSS and descriptors against simulated hours) to
`--out`. Growth is the least-squares slope after `--warmup-h`.

Simulated time is what the controller and the autopilot see (poses, setpoints, the
mission); the service's own timers (minimum-rate re-sends at 20 Hz, supervision, mission
polls every 2 s, state telemetry at 10 Hz) run on its wall clock, so the soak covers
`duration / speedup` of those: the slopes are given per simulated and per wall hour.

    nice -n 19 .venv/bin/python benchmarks/soak.py                  # 6 h simulated at 12x
    .venv/bin/python benchmarks/soak.py --duration-h 1 --speedup 8
    .venv/bin/python benchmarks/soak.py --quick                      # seconds: shows it works
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import os
import socket
import sys
import time
import tomllib
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from bench_autopilot import ORIGIN, survey_waypoints
from benchlib import (
    ROOT,
    Child,
    JsonLinesTail,
    cpu_seconds,
    free_port,
    machine_line,
    memory_mb,
)
from matplotlib.figure import Figure

from guidance.config.locations import DEFAULT_CONFIG
from guidance.protocol.mission import mission_items_from_local
from guidance.tools.rig import StubPilot, toml_text
from sitl.process import SitlProcess

SERVICE_COMPONENT = 191
STOPPED_PREFIX = "guidance stopped: "


@dataclass
class Sample:
    """One row of the table: the service's resources and what reached the vehicle."""

    sim_h: float
    wall_min: float
    rss_mb: float
    peak_rss_mb: float
    fds: int
    cpu_percent: float  # of one core, since the previous row
    setpoints: int  # received by the stub so far
    gap_sim_s: float  # largest gap between setpoints at the stub since the previous row
    gap_wall_ms: float
    flying_gap_sim_s: float  # the same between two moving setpoints (not holding)
    missions_done: int
    recorder_rss_mb: float
    recorder_fds: int
    recording_mb: float


@dataclass
class SetpointTail:
    """Follows the stub's setpoint log as it grows: counts the service's setpoints and the
    largest gaps between them, in simulated and in wall time, overall and since the last
    `new_window()`; `flying_*` only between two moving setpoints (velocity or yaw rate not
    zero: tracking, not holding at the end of a survey)."""

    path: Path
    count: int = 0
    last_t_s: float | None = None
    last_wall_s: float | None = None
    gap_sim_s: float = 0.0
    gap_wall_s: float = 0.0
    gap_at_sim_s: float = 0.0
    flying_gap_sim_s: float = 0.0
    flying_gap_wall_s: float = 0.0
    window_gap_sim_s: float = 0.0
    window_gap_wall_s: float = 0.0
    window_flying_gap_sim_s: float = 0.0
    last_moving: bool = False
    _tail: JsonLinesTail = field(init=False)

    def __post_init__(self) -> None:
        self._tail = JsonLinesTail(self.path)

    def poll(self) -> None:
        for record in self._tail.read():
            if record["source_component"] != SERVICE_COMPONENT:
                continue
            self.count += 1
            t_s, wall_s = float(record["t_s"]), float(record["wall_s"])
            moving = any(record[k] for k in ("vx", "vy", "yaw_rate"))
            if self.last_t_s is not None and self.last_wall_s is not None:
                gap_s, gap_wall_s = t_s - self.last_t_s, wall_s - self.last_wall_s
                if gap_s > self.gap_sim_s:
                    self.gap_sim_s, self.gap_at_sim_s = gap_s, t_s
                self.gap_wall_s = max(self.gap_wall_s, gap_wall_s)
                self.window_gap_sim_s = max(self.window_gap_sim_s, gap_s)
                self.window_gap_wall_s = max(self.window_gap_wall_s, gap_wall_s)
                if moving and self.last_moving:
                    self.flying_gap_sim_s = max(self.flying_gap_sim_s, gap_s)
                    self.flying_gap_wall_s = max(self.flying_gap_wall_s, gap_wall_s)
                    self.window_flying_gap_sim_s = max(self.window_flying_gap_sim_s, gap_s)
            self.last_t_s, self.last_wall_s, self.last_moving = t_s, wall_s, moving

    def new_window(self) -> tuple[float, float, float]:
        """The largest gaps since the last call: sim s, wall s, sim s while flying."""
        gaps = (self.window_gap_sim_s, self.window_gap_wall_s, self.window_flying_gap_sim_s)
        self.window_gap_sim_s = self.window_gap_wall_s = self.window_flying_gap_sim_s = 0.0
        return gaps


def write_files(
    out: Path, waypoints: Sequence[tuple[float, float]], companion: int, zenoh_port: int,
    pose_rate_hz: float,
) -> tuple[Path, Path]:  # fmt: skip
    """The stub's scenario (the survey, the vehicle at its first waypoint) and the
    service's configuration (the shipped one: link, telemetry endpoint, pose rate)."""
    scenario = out / "survey.toml"
    start_n, start_e = waypoints[0]
    scenario.write_text(
        'name = "survey"\ndescription = "the soak\'s survey"\n'
        f"[start]\nx_m = {start_n - 0.5}\ny_m = {start_e}\nyaw_deg = 0.0\n"
        f"[origin]\nlat_deg = {ORIGIN.lat_deg}\nlon_deg = {ORIGIN.lon_deg}\nalt_m = 0.0\n"
        f"[trajectory]\nspeed_m_s = 0.5\nwaypoints_m = {json.dumps([list(p) for p in waypoints])}\n"
        '[controller]\npreset = "table1"\n'
    )
    data = tomllib.loads(DEFAULT_CONFIG.read_text(encoding="utf-8"))
    data["autopilot"]["link"] = f"udpout:127.0.0.1:{companion}"
    data["autopilot"]["pose_rate_hz"] = pose_rate_hz
    data["telemetry"].update(enabled=True, listen=[f"tcp/127.0.0.1:{zenoh_port}"], connect=[])
    config = out / "service.toml"
    config.write_text(toml_text(data))
    return scenario, config


def open_fds(pid: int) -> int:
    return len(os.listdir(f"/proc/{pid}/fd"))


def slope_per_h(xs: Sequence[float], ys: Sequence[float]) -> float:
    """Least-squares slope of ys against xs (hours): units per hour; nan if < 2 points."""
    if len(xs) < 2:
        return math.nan
    mx, my = sum(xs) / len(xs), sum(ys) / len(ys)
    sxx = sum((x - mx) ** 2 for x in xs)
    return sum((x - mx) * (y - my) for x, y in zip(xs, ys, strict=True)) / sxx if sxx else 0.0


def final_counters(service: Child) -> dict[str, Any]:
    """The service's last log line (`guidance stopped: ... counters {...}`), parsed."""
    for _, line in reversed(service.lines):
        _, found, rest = line.partition(STOPPED_PREFIX)
        if found:
            head, _, counters = rest.partition(" counters ")
            return {"line": found + rest, "head": head, "counters": json.loads(counters)}
    raise RuntimeError(f"the service logged no final line:\n{service.tail()}")


@dataclass
class RecordingCheck:
    """The recording read back line by line."""

    lines: int = 0
    bad_lines: list[int] = field(default_factory=list)
    by_kind: dict[str, int] = field(default_factory=dict)
    setpoint_seq_missed: int = 0
    invalid: int = 0
    last_state: dict[str, Any] | None = None


def check_recording(path: Path) -> RecordingCheck:
    check = RecordingCheck()
    last_seq: int | None = None
    with path.open("rb") as recording:
        for number, raw in enumerate(recording, start=1):
            check.lines += 1
            try:
                record = json.loads(raw)
            except ValueError:
                check.bad_lines.append(number)
                continue
            if number == 1:
                continue  # the header
            kind = str(record.get("kind"))
            check.by_kind[kind] = check.by_kind.get(kind, 0) + 1
            check.invalid += bool(record.get("problems"))
            message = record.get("message")
            if kind == "setpoint" and isinstance(message, dict):
                seq = int(message["seq"])
                if last_seq is not None and seq > last_seq + 1:
                    check.setpoint_seq_missed += seq - last_seq - 1
                last_seq = seq
            if kind == "state" and isinstance(message, dict):
                check.last_state = message
    return check


def plot(samples: Sequence[Sample], warmup_h: float, path: Path, title: str) -> None:
    hours = [s.sim_h for s in samples]
    figure = Figure(figsize=(8, 5.5))
    rss_axis, fd_axis = figure.subplots(2, 1, sharex=True)
    rss_axis.plot(hours, [s.rss_mb for s in samples], "o-", label="RSS")
    rss_axis.plot(hours, [s.peak_rss_mb for s in samples], "--", label="peak RSS (VmHWM)")
    rss_axis.set_ylabel("service memory, MB")
    rss_axis.legend(loc="lower right")
    fd_axis.step(hours, [s.fds for s in samples], where="post", label="service")
    fd_axis.step(hours, [s.recorder_fds for s in samples], where="post", label="recorder")
    fd_axis.set_ylabel("open file descriptors")
    fd_axis.set_xlabel("simulated time, h")
    fd_axis.legend(loc="lower right")
    for axis in (rss_axis, fd_axis):
        axis.axvspan(0.0, warmup_h, color="0.9", zorder=0)
        axis.grid(alpha=0.3)
    low, high = min(s.fds for s in samples), max(s.fds for s in samples)
    fd_axis.set_ylim(0, max(high, *(s.recorder_fds for s in samples)) + 5)
    rss_axis.set_title(title, fontsize=9)
    figure.text(0.01, 0.01, f"shaded: warm-up; service fds {low}-{high}", fontsize=7)
    figure.tight_layout()
    figure.savefig(path, dpi=110)


async def wait_for_line(child: Child, text: str, count: int, timeout_s: float) -> None:
    """Until `child` has printed `count` lines containing `text`."""
    deadline = time.monotonic() + timeout_s
    while sum(text in line for _, line in child.lines) < count:
        if child.process.returncode is not None:
            raise RuntimeError(f"process {child.pid} exited:\n{child.tail()}")
        if time.monotonic() > deadline:
            raise TimeoutError(f"no {text!r} (#{count}) within {timeout_s} s:\n{child.tail()}")
        await asyncio.sleep(0.1)


async def soak(args: argparse.Namespace) -> int:
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    survey = survey_waypoints(legs=args.lanes, leg_m=args.lane_m, step_m=args.spacing_m)
    missions = [
        mission_items_from_local(survey, ORIGIN),
        mission_items_from_local(survey[::-1], ORIGIN),
    ]
    companion, gcs, zenoh_port = free_port(), free_port(), free_port(socket.SOCK_STREAM)
    scenario, config = write_files(out, survey, companion, zenoh_port, args.pose_rate_hz)
    setpoint_log, recording = out / "setpoints.jsonl", out / "recording.jsonl"
    stub_args = [
        "--scenario", str(scenario), "--speedup", f"{args.speedup:g}",
        "--link", f"udpin:127.0.0.1:{companion}", "--link", f"udpin:127.0.0.1:{gcs}",
        "--setpoint-log", str(setpoint_log),
    ]  # fmt: skip
    duration_sim_s = args.duration_h * 3600.0
    sample_wall_s = args.sample_min * 60.0 / args.speedup
    print(machine_line())
    print(
        f"soak: {len(survey)}-waypoint survey ({args.lanes} lanes of {args.lane_m:g} m, "
        f"{args.spacing_m:g} m apart) flown back and forth for {args.duration_h:g} h simulated "
        f"at {args.speedup:g}x ({args.duration_h * 60 / args.speedup:.1f} min wall), poses at "
        f"{args.pose_rate_hz:g} Hz, telemetry on, a recorder subscribed; a row every "
        f"{args.sample_min:g} simulated min",
        flush=True,
    )
    tail = SetpointTail(setpoint_log)
    samples: list[Sample] = []
    async with SitlProcess(stub_args, log_path=out / "sitl.log") as stub:
        service = await Child.start("-m", "guidance", "run", "--config", str(config))
        recorder = await Child.start(
            "-m",
            "guidance",
            "record",
            str(recording),
            "--force",
            "--connect",
            f"tcp/127.0.0.1:{zenoh_port}",
        )
        pilot = await StubPilot.open(gcs)
        try:
            await wait_for_line(service, "-> ready", 1, 60.0)
            await pilot.engage()
            await wait_for_line(service, "ready -> tracking", 1, 30.0)
            started_wall_s = time.monotonic()
            cpu_before, wall_before = cpu_seconds(service.pid), started_wall_s
            done_seen, next_sample_s = 0, started_wall_s
            header = (
                "  sim h   wall min   RSS MB   peak MB   fds   CPU %   setpoints   "
                "gap sim s   flying   gap wall ms   surveys   rec RSS   rec fds   rec MB"
            )
            print(header, flush=True)
            while True:
                now_s = time.monotonic()
                for name, child in (("service", service), ("recorder", recorder)):
                    if child.process.returncode is not None:
                        code = child.process.returncode
                        raise RuntimeError(f"the {name} exited ({code}):\n{child.tail()}")
                tail.poll()
                done = sum("mission done" in line for _, line in service.lines)
                if done > done_seen:  # fly it again, the other way
                    done_seen = done
                    await pilot.upload(missions[done % 2])
                sim_s = (tail.last_t_s or 0.0) if tail.count else 0.0
                if now_s >= next_sample_s or sim_s >= duration_sim_s:
                    rss_mb, peak_mb = memory_mb(service.pid)
                    cpu_s = cpu_seconds(service.pid)
                    gap_sim_s, gap_wall_s, flying_gap_sim_s = tail.new_window()
                    sample = Sample(
                        sim_h=sim_s / 3600.0,
                        wall_min=(now_s - started_wall_s) / 60.0,
                        rss_mb=rss_mb,
                        peak_rss_mb=peak_mb,
                        fds=open_fds(service.pid),
                        cpu_percent=100.0 * (cpu_s - cpu_before) / max(now_s - wall_before, 1e-9),
                        setpoints=tail.count,
                        gap_sim_s=gap_sim_s,
                        gap_wall_ms=1000.0 * gap_wall_s,
                        flying_gap_sim_s=flying_gap_sim_s,
                        missions_done=done,
                        recorder_rss_mb=memory_mb(recorder.pid)[0],
                        recorder_fds=open_fds(recorder.pid),
                        recording_mb=recording.stat().st_size / 1e6 if recording.exists() else 0,
                    )
                    cpu_before, wall_before = cpu_s, now_s
                    samples.append(sample)
                    print(
                        f"  {sample.sim_h:5.2f}   {sample.wall_min:8.1f}   {sample.rss_mb:6.1f}"
                        f"   {sample.peak_rss_mb:7.1f}   {sample.fds:3d}   "
                        f"{sample.cpu_percent:5.1f}   {sample.setpoints:9d}   "
                        f"{sample.gap_sim_s:9.3f}   {sample.flying_gap_sim_s:6.3f}   "
                        f"{sample.gap_wall_ms:11.1f}   "
                        f"{sample.missions_done:7d}   {sample.recorder_rss_mb:7.1f}   "
                        f"{sample.recorder_fds:7d}   {sample.recording_mb:6.1f}",
                        flush=True,
                    )
                    next_sample_s += sample_wall_s
                    if sim_s >= duration_sim_s:
                        break
                await asyncio.sleep(min(1.0, sample_wall_s / 4))
            wall_total_s = time.monotonic() - started_wall_s
            await service.stop()
            final = final_counters(service)
            sent = int(final["counters"]["setpoints_sent"])
            deadline = time.monotonic() + 10.0
            while tail.count < sent and time.monotonic() < deadline:
                await asyncio.sleep(0.1)
                tail.poll()
            deadline = time.monotonic() + 10.0  # until the service's token is gone
            while b'"kind":"gone"' not in tail_bytes(recording) and time.monotonic() < deadline:
                await asyncio.sleep(0.1)
            recorder_code = await recorder.stop()
        finally:
            await pilot.close()
            for name, child in (("service", service), ("recorder", recorder)):
                await child.stop()
                (out / f"{name}.log").write_text("".join(f"{line}\n" for _, line in child.lines))
        stub_code = await stub.stop()
    check = check_recording(recording)
    return report(
        args, samples, tail, final, check, recorder_code, stub_code, wall_total_s, len(survey)
    )


def tail_bytes(path: Path, size: int = 65536) -> bytes:
    with path.open("rb") as file:
        file.seek(max(0, path.stat().st_size - size))
        return file.read()


def report(
    args: argparse.Namespace,
    samples: list[Sample],
    tail: SetpointTail,
    final: dict[str, Any],
    check: RecordingCheck,
    recorder_code: int,
    stub_code: int | None,
    wall_total_s: float,
    waypoints: int,
) -> int:
    warm = [s for s in samples if s.sim_h >= args.warmup_h] or samples[-2:]
    rss_per_sim_h = slope_per_h([s.sim_h for s in warm], [s.rss_mb for s in warm])
    rss_per_wall_h = slope_per_h([s.wall_min / 60 for s in warm], [s.rss_mb for s in warm])
    fds_after = [s.fds for s in warm]
    sent = int(final["counters"]["setpoints_sent"])
    last_state = check.last_state or {}
    summary: dict[str, Any] = {
        "simulated_h": samples[-1].sim_h,
        "wall_min": wall_total_s / 60.0,
        "speedup": args.speedup,
        "pose_rate_hz": args.pose_rate_hz,
        "waypoints": waypoints,
        "missions_done": samples[-1].missions_done,
        "warmup_h": args.warmup_h,
        "rss_mb_start": samples[0].rss_mb,
        "rss_mb_after_warmup": warm[0].rss_mb,
        "rss_mb_end": samples[-1].rss_mb,
        "peak_rss_mb": max(s.peak_rss_mb for s in samples),
        "rss_growth_mb_per_sim_h": rss_per_sim_h,
        "rss_growth_mb_per_wall_h": rss_per_wall_h,
        "fds_after_warmup_min": min(fds_after),
        "fds_after_warmup_max": max(fds_after),
        "fd_growth": fds_after[-1] - fds_after[0],
        "setpoints_sent": sent,
        "setpoints_received": tail.count,
        "largest_gap_sim_s": tail.gap_sim_s,
        "largest_gap_at_sim_h": tail.gap_at_sim_s / 3600.0,
        "largest_gap_wall_ms": 1000.0 * tail.gap_wall_s,
        "largest_flying_gap_sim_s": tail.flying_gap_sim_s,
        "largest_flying_gap_wall_ms": 1000.0 * tail.flying_gap_wall_s,
        "service_final_line": final["line"],
        "recording_lines": check.lines,
        "recording_bad_lines": check.bad_lines,
        "recording_by_kind": check.by_kind,
        "recording_invalid_samples": check.invalid,
        "recording_setpoints_missed": check.setpoint_seq_missed,
        "recording_last_state": {
            k: last_state.get(k) for k in ("state", "stop_reason", "last_fault", "counters")
        },
        "recorder_exit": recorder_code,
        "stub_exit": stub_code,
        "meets_rss_target": rss_per_sim_h <= 1.0 and rss_per_wall_h <= 1.0,
        "meets_fd_target": fds_after[-1] <= fds_after[0],
        "machine": machine_line(),
    }
    out: Path = args.out
    (out / "soak.json").write_text(
        json.dumps(
            {
                "options": {k: str(v) for k, v in vars(args).items()},
                "summary": summary,
                "samples": [asdict(s) for s in samples],
            },
            indent=1,
        )
    )
    title = (
        f"service flying a {waypoints}-waypoint survey, {summary['simulated_h']:.1f} h simulated "
        f"at {args.speedup:g}x, telemetry + recorder: RSS {rss_per_sim_h:+.2f} MB/h after warm-up"
    )
    plot(samples, args.warmup_h, out / "soak.png", title)
    print(
        f"\n{summary['simulated_h']:.2f} h simulated in {summary['wall_min']:.1f} min wall, "
        f"{summary['missions_done']} surveys flown"
    )
    print(
        f"service RSS {summary['rss_mb_start']:.1f} MB at the start, "
        f"{summary['rss_mb_after_warmup']:.1f} MB after the {args.warmup_h:g} h warm-up, "
        f"{summary['rss_mb_end']:.1f} MB at the end (peak {summary['peak_rss_mb']:.1f} MB): "
        f"growth {rss_per_sim_h:+.3f} MB per simulated hour, {rss_per_wall_h:+.3f} MB per wall "
        f"hour (target <= 1 MB/h: {'met' if summary['meets_rss_target'] else 'NOT met'})"
    )
    print(
        f"service open fds after warm-up {min(fds_after)}-{max(fds_after)}, growth "
        f"{summary['fd_growth']:+d} (target none: "
        f"{'met' if summary['meets_fd_target'] else 'NOT met'})"
    )
    print(
        f"setpoints: {sent} sent by the service, {tail.count} received by the stub "
        f"({'all reached the vehicle' if sent == tail.count else 'MISMATCH'}); largest gap "
        f"{tail.gap_sim_s:.3f} s simulated (at {summary['largest_gap_at_sim_h']:.2f} h), "
        f"{summary['largest_gap_wall_ms']:.1f} ms wall; while flying (not holding) "
        f"{tail.flying_gap_sim_s:.3f} s simulated, {1000 * tail.flying_gap_wall_s:.1f} ms wall"
    )
    kinds = ", ".join(f"{k} {n}" for k, n in sorted(check.by_kind.items()))
    same = last_state.get("counters") == final["counters"]
    print(
        f"recording: {check.lines} lines, {len(check.bad_lines)} not JSON, {check.invalid} "
        f"invalid samples ({kinds}); setpoint messages it missed (seq gaps): "
        f"{check.setpoint_seq_missed}; its last state: {last_state.get('state')} "
        f"({last_state.get('stop_reason')}), counters "
        f"{'as the final log line' if same else 'DIFFER'}"
    )
    print(f"service: {final['line'][:160]}...")
    print(f"wrote {out / 'soak.json'} and {out / 'soak.png'}")
    if not args.keep_logs:
        for name in ("setpoints.jsonl", "recording.jsonl"):
            (out / name).unlink(missing_ok=True)
    ok = (
        sent == tail.count
        and not check.bad_lines
        and recorder_code == 0
        and last_state.get("counters") == final["counters"]
    )
    return 0 if ok else 1


def parse(argv: Sequence[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    parser.add_argument("--duration-h", type=float, default=6.0, help="simulated hours (6)")
    parser.add_argument("--speedup", type=float, default=12.0, help="the stub's speed-up (12)")
    parser.add_argument("--pose-rate-hz", type=float, default=50.0, help="pose rate (50)")
    parser.add_argument("--sample-min", type=float, default=10.0, help="simulated min a row")
    parser.add_argument("--warmup-h", type=float, default=1.0, help="simulated warm-up hours")
    parser.add_argument("--lanes", type=int, default=100, help="survey lanes (2 waypoints each)")
    parser.add_argument("--lane-m", type=float, default=10.0, help="lane length, m")
    parser.add_argument("--spacing-m", type=float, default=2.0, help="lane spacing, m")
    parser.add_argument("--out", type=Path, default=ROOT / "out" / "soak", help="output folder")
    parser.add_argument(
        "--keep-logs", action="store_true", help="keep the setpoint log and the recording"
    )
    parser.add_argument(
        "--quick", action="store_true", help="a tiny run that only shows the script works"
    )
    args = parser.parse_args(argv)
    if args.quick:
        args.duration_h, args.sample_min, args.warmup_h = 0.05, 0.5, 0.02
        args.lanes, args.lane_m = 3, 3.0
    return args


if __name__ == "__main__":
    sys.exit(asyncio.run(soak(parse())))
