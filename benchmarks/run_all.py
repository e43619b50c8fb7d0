"""`make bench`: every benchmark figure, in one run, with the machine it ran on.

Runs each benchmark script as its own process, one after the other (so none inherits
another's threads, sockets or garbage), and prints their figures as they come:

1. controller_step.py     mean cost of a control step (batches), path sample, 10 000 waypoints
2. controller_cost.py     single control steps and the shunting layer: median and p99
3. pose_latency.py        pose-to-setpoint latency and CPU per pose against the floors, and
                          on missions of 4, 1000 and 10 000 waypoints
4. loop_timing.py         setpoint interval jitter at 20 and 50 Hz, idle and one core loaded
5. service_resources.py   CPU, RSS and start-up of the service flying at 50 Hz, import times
6. mission_vs_mavsdk.py   mission download, 10 / 100 / 1000 waypoints from the stub and 600
                          from the real ArduSub SITL (ARDUSUB_SITL), against MAVSDK
7. simulation_speed.py    the paper's scenarios in process and through the MAVLink loop
8. fleet.py               1-16 vehicles through one zenoh router: CPU, delivery, latency

    .venv/bin/python benchmarks/run_all.py            # a few minutes on 2 cores
    .venv/bin/python benchmarks/run_all.py --quick    # seconds: shows every script works
    .venv/bin/python benchmarks/run_all.py --only pose_latency loop_timing
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time

from benchlib import BENCH_DIR, ROOT, machine_line

SCRIPTS = (
    "controller_step",
    "controller_cost",
    "pose_latency",
    "loop_timing",
    "service_resources",
    "mission_vs_mavsdk",
    "simulation_speed",
    "fleet",
)
WITHOUT_QUICK = frozenset({"controller_step"})  # it has no --quick; skipped by a quick run


def main() -> int:
    parser = argparse.ArgumentParser(description="Run every benchmark of the project.")
    parser.add_argument("--quick", action="store_true", help="tiny runs: only shows they work")
    parser.add_argument("--only", nargs="+", choices=SCRIPTS, metavar="NAME", help="these only")
    args = parser.parse_args()
    chosen = [name for name in SCRIPTS if args.only is None or name in args.only]
    if args.quick:
        chosen = [name for name in chosen if name not in WITHOUT_QUICK]
    print(machine_line(), flush=True)
    began = time.perf_counter()
    failed = []
    for name in chosen:
        print(f"\n== {name}", flush=True)
        started = time.perf_counter()
        command = [sys.executable, str(BENCH_DIR / f"{name}.py")]
        if args.quick:
            command.append("--quick")
        result = subprocess.run(command, cwd=ROOT, check=False)
        if result.returncode != 0:
            failed.append(name)
        print(f"   ({time.perf_counter() - started:.1f} s)", flush=True)
    print(f"\nall benchmarks: {time.perf_counter() - began:.0f} s; {machine_line()}")
    if failed:
        print(f"FAILED: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
