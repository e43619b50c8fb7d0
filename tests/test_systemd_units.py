"""The systemd units under deploy/systemd: systemd's own checker accepts them, the service unit
is hardened to an exposure of 2.0 or better, and it asks for what the service needs."""

from __future__ import annotations

import asyncio
import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from notify_flight import flying_service
from unit_sandbox import sandboxed, unit_settings

from guidance.cli import build_parser
from guidance.telemetry.keys import message_key
from guidance.telemetry.session import close_session, open_session, undeclare
from guidance.tools.ports import free_tcp_port

ROOT = Path(__file__).resolve().parent.parent
UNIT_DIR = ROOT / "deploy" / "systemd"
SERVICE = UNIT_DIR / "guidance.service"
SITL = UNIT_DIR / "guidance-sitl@.service"
UNITS = [SERVICE, SITL]

INSTALL_BIN = "/opt/guidance/bin/"
"""Where the units expect the virtual environment's console scripts."""
VENV_BIN = Path(sys.executable).parent
"""Where they are in this checkout's virtual environment."""

MAX_EXPOSURE = 2.0
QUIET_ENV = {**os.environ, "SYSTEMD_LOG_COLOR": "0", "SYSTEMD_COLORS": "0", "LC_ALL": "C.UTF-8"}


def parse_unit(text: str) -> list[tuple[str, str, str]]:
    """(section, key, value) for every assignment, in order; repeated keys stay repeated."""
    entries = []
    section = ""
    for raw in text.splitlines():
        line = raw.strip()
        if not line or line.startswith(("#", ";")):
            continue
        if line.startswith("[") and line.endswith("]"):
            section = line[1:-1]
            continue
        key, sep, value = line.partition("=")
        assert sep, f"not an assignment: {raw!r}"
        entries.append((section, key.strip(), value.strip()))
    return entries


def values(unit: Path, section: str, key: str) -> list[str]:
    return [v for s, k, v in parse_unit(unit.read_text()) if (s, k) == (section, key)]


def value(unit: Path, section: str, key: str) -> str:
    found = values(unit, section, key)
    assert len(found) == 1, f"{unit.name}: [{section}] {key}= set {len(found)} times"
    return found[0]


@pytest.fixture(scope="session")
def systemd_analyze() -> str:
    """The `systemd-analyze` binary, installed from Debian's systemd package if missing."""
    found = shutil.which("systemd-analyze")
    if found is None and os.geteuid() == 0 and shutil.which("apt-get"):
        apt_env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
        subprocess.run(["apt-get", "update"], check=True, env=apt_env, timeout=600)
        subprocess.run(
            ["apt-get", "install", "-y", "--no-install-recommends", "systemd"],
            check=True,
            env=apt_env,
            timeout=600,
        )
        found = shutil.which("systemd-analyze")
    if found is None:
        pytest.fail("systemd-analyze is missing: install Debian's `systemd` package (as root)")
    return found


def installed_copy(unit: Path, directory: Path, text: str | None = None) -> Path:
    """The unit as it would be installed, with only the install prefix of its Exec lines
    pointed at this checkout's virtual environment (verify checks that the binaries exist)."""
    original = unit.read_text() if text is None else text
    rewritten = re.sub(
        rf"^(Exec\w+=)(\S*){re.escape(INSTALL_BIN)}",
        lambda m: f"{m.group(1)}{m.group(2)}{VENV_BIN}/",
        original,
        flags=re.MULTILINE,
    )
    changed = [
        (old, new)
        for old, new in zip(original.splitlines(), rewritten.splitlines(), strict=True)
        if old != new
    ]
    assert changed, f"{unit.name} runs nothing from {INSTALL_BIN}"
    assert all(old.startswith("Exec") for old, _ in changed)
    copy = directory / unit.name
    copy.write_text(rewritten)
    return copy


def verify(systemd_analyze: str, unit: Path) -> tuple[int, str]:
    """Exit status and every line `systemd-analyze verify` printed (warnings included)."""
    result = subprocess.run(
        [systemd_analyze, "verify", str(unit)],
        check=False,
        capture_output=True,
        text=True,
        env=QUIET_ENV,
        cwd=unit.parent,
        timeout=120,
    )
    return result.returncode, (result.stdout + result.stderr).strip()


def exposure(systemd_analyze: str, unit: Path) -> float:
    result = subprocess.run(
        [systemd_analyze, "security", "--offline=yes", "--no-pager", str(unit)],
        check=False,
        capture_output=True,
        text=True,
        env=QUIET_ENV,
        timeout=120,
    )
    match = re.search(r"Overall exposure level for \S+: (\d+\.\d+)", result.stdout)
    assert match, f"no exposure level in:\n{result.stdout}\n{result.stderr}"
    return float(match.group(1))


def test_console_scripts_of_the_units_exist_in_the_venv() -> None:
    for name in ("guidance", "guidance-sitl"):
        assert (VENV_BIN / name).is_file(), f"{VENV_BIN / name} missing: pip install -e ."


@pytest.mark.parametrize("unit", UNITS, ids=lambda unit: unit.name)
def test_systemd_analyze_verify_accepts_the_unit(
    unit: Path, systemd_analyze: str, tmp_path: Path
) -> None:
    status, output = verify(systemd_analyze, installed_copy(unit, tmp_path))
    assert (status, output) == (0, ""), output


def test_verify_as_used_here_reports_a_misspelt_key(systemd_analyze: str, tmp_path: Path) -> None:
    """Unknown keys only warn (exit 0): the check above fails on any output for that reason."""
    broken = SERVICE.read_text().replace("WatchdogSec=", "WatchdogSek=")
    _, output = verify(systemd_analyze, installed_copy(SERVICE, tmp_path, broken))
    assert "Unknown key 'WatchdogSek'" in output


def test_verify_as_used_here_reports_a_missing_binary(systemd_analyze: str, tmp_path: Path) -> None:
    copy = installed_copy(SERVICE, tmp_path)
    copy.write_text(copy.read_text().replace(f"{VENV_BIN}/guidance ", f"{VENV_BIN}/nothing "))
    status, output = verify(systemd_analyze, copy)
    assert status != 0
    assert "nothing" in output


@pytest.mark.parametrize("unit", UNITS, ids=lambda unit: unit.name)
def test_security_exposure_is_at_most_2(
    unit: Path, systemd_analyze: str, capsys: pytest.CaptureFixture[str]
) -> None:
    level = exposure(systemd_analyze, unit)
    with capsys.disabled():
        print(f"\nsystemd-analyze security --offline=yes {unit.name}: exposure {level:.1f}")
    assert level <= MAX_EXPOSURE


def test_exposure_check_tells_a_hardened_unit_from_a_bare_one(
    systemd_analyze: str, tmp_path: Path
) -> None:
    bare = tmp_path / "guidance.service"
    bare.write_text(
        "\n".join(
            line
            for line in SERVICE.read_text().splitlines()
            if not line.startswith(("Protect", "Private", "Restrict", "SystemCall", "Capab"))
        )
    )
    assert exposure(systemd_analyze, bare) > MAX_EXPOSURE >= exposure(systemd_analyze, SERVICE)


def test_service_unit_is_a_watched_notify_daemon() -> None:
    assert value(SERVICE, "Service", "Type") == "notify"
    assert value(SERVICE, "Service", "NotifyAccess") == "main"
    assert value(SERVICE, "Service", "Restart") == "on-failure"
    watchdog = value(SERVICE, "Service", "WatchdogSec")
    assert re.fullmatch(r"\d+s", watchdog) and 1 <= int(watchdog[:-1]) <= 10
    assert value(SERVICE, "Service", "ExecStart") == (
        f"{INSTALL_BIN}guidance run --config /etc/guidance/guidance.toml"
    )
    assert value(SERVICE, "Service", "StandardError") == "journal"
    assert value(SERVICE, "Install", "WantedBy") == "multi-user.target"


def test_service_runs_unprivileged_with_the_serial_ports_only() -> None:
    assert value(SERVICE, "Service", "DynamicUser") == "yes"
    assert value(SERVICE, "Service", "User") != "root"
    assert "dialout" in value(SERVICE, "Service", "SupplementaryGroups").split()
    assert value(SERVICE, "Service", "DevicePolicy") == "closed"
    allowed = {entry.split()[0] for entry in values(SERVICE, "Service", "DeviceAllow")}
    assert allowed == {"char-ttyUSB", "char-ttyACM", "char-ttyAMA", "char-ttyS"}
    assert value(SERVICE, "Service", "CapabilityBoundingSet") == ""
    families = set(value(SERVICE, "Service", "RestrictAddressFamilies").split())
    assert {"AF_UNIX", "AF_INET", "AF_INET6"} <= families
    assert "localhost" in value(SERVICE, "Service", "IPAddressAllow").split()


def test_sitl_template_passes_its_instance() -> None:
    exec_start = value(SITL, "Service", "ExecStart")
    assert exec_start.startswith(f"{INSTALL_BIN}guidance-sitl ")
    assert "--instance %i" in exec_start
    assert "--scenario ${GUIDANCE_SITL_SCENARIO}" in exec_start
    assert "GUIDANCE_SITL_SCENARIO=polyline" in values(SITL, "Service", "Environment")


def unit_environment(unit: Path) -> dict[str, str]:
    """The variables the unit's Environment= lines set."""
    pairs = [
        word.partition("=") for line in unit_settings(unit, "Environment") for word in line.split()
    ]
    return {name: value for name, _, value in pairs}


async def test_service_flies_inside_its_units_sandbox(systemd_analyze: str, tmp_path: Path) -> None:
    """The service, its zenoh telemetry included, under the unit's NoNewPrivileges=,
    MemoryDenyWriteExecute= and SystemCallFilter= (emulated without systemd), and with its
    Environment=: it gets ready, tracks the stub's mission, publishes, and stops cleanly."""
    port = free_tcp_port()
    samples: list[str] = []
    subscriber_session = open_session("peer", [], [f"tcp/127.0.0.1:{port}"])
    try:
        subscriber = subscriber_session.declare_subscriber(
            message_key("uuv", "sub1", "state"), lambda sample: samples.append(str(sample.key_expr))
        )
        async with flying_service(
            tmp_path,
            watchdog_usec=4_000_000,
            prefix=sandboxed(systemd_analyze, SERVICE, [], tmp_path),
            environment=unit_environment(SERVICE),
            telemetry_port=port,
        ) as flight:
            await flight.until("READY=1")
            await flight.until("STATUS=tracking")
            await flight.until("WATCHDOG=1")
            deadline = asyncio.get_running_loop().time() + 30.0
            while not samples and asyncio.get_running_loop().time() < deadline:
                await asyncio.sleep(0.1)
            assert samples, f"no telemetry from the sandboxed service\n{flight.output()}"
            flight.signal(signal.SIGTERM)
            await flight.until("STOPPING=1")
            assert await flight.exit_code() == 0, flight.output()
        undeclare(subscriber)
    finally:
        close_session(subscriber_session)


def unit_argv(unit: Path, instance: str = "0") -> list[str]:
    """ExecStart= split as systemd splits it, with %i and the unit's Environment= expanded."""
    line = value(unit, "Service", "ExecStart").replace("%i", instance)
    for name, setting in unit_environment(unit).items():
        line = line.replace("${" + name + "}", setting)
    return shlex.split(line)


def test_service_command_line_is_the_guidance_cli() -> None:
    argv = unit_argv(SERVICE)
    assert Path(argv[0]).name == "guidance"
    args = build_parser().parse_args(argv[1:])
    assert args.command == "run"
    assert args.config == "/etc/guidance/guidance.toml"


def installed_copy_of_the_packages(prefix: Path) -> Path:
    """A virtual environment at `prefix` holding what a regular (non-editable) install of
    pyproject.toml puts there: the packages (setuptools' packages.find) in site-packages and
    the configuration (data-files) under share/, without the checkout around them. Returns
    its python. The dependencies come from this test's own environment via PYTHONPATH."""
    import setuptools  # type: ignore[import-untyped]  # noqa: PLC0415  (only here)

    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(prefix)], check=True)
    python = prefix / "bin" / "python"
    site = Path(
        subprocess.run(
            [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
            capture_output=True, text=True, check=True,
        ).stdout.strip()
    )  # fmt: skip
    setup = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    for package in setuptools.find_packages(
        str(ROOT), include=setup["packages"]["find"]["include"]
    ):
        source = ROOT / package.replace(".", "/")
        shutil.copytree(source, site / package.replace(".", "/"), dirs_exist_ok=True,
                        ignore=shutil.ignore_patterns("__pycache__"))  # fmt: skip
    for target_dir, patterns in setup["data-files"].items():
        (prefix / target_dir).mkdir(parents=True, exist_ok=True)
        for pattern in patterns:
            for source in ROOT.glob(pattern):
                shutil.copy2(source, prefix / target_dir / source.name)
    return python


def test_sitl_unit_command_line_runs_from_an_installed_package(tmp_path: Path) -> None:
    """`guidance-sitl --scenario polyline --instance 0`, with the installed packages only
    (as under /opt/guidance, no checkout): it must find its scenario and become ready.
    `--link` replaces the instance's fixed ports with a free one."""
    python = installed_copy_of_the_packages(tmp_path / "venv")
    dependencies = next(p for p in sys.path if p.endswith("site-packages"))
    where = subprocess.run(
        [str(python), "-c", "from guidance.config.locations import CONFIG_DIR; print(CONFIG_DIR)"],
        cwd=tmp_path, env={**os.environ, "PYTHONPATH": dependencies},
        capture_output=True, text=True, check=True,
    ).stdout.strip()  # fmt: skip
    assert Path(where).is_relative_to(tmp_path / "venv"), where  # not the checkout's config/
    argv = [*unit_argv(SITL)[1:], "--link", "udpin:127.0.0.1:0"]
    run_cli = "import sys; from sitl.cli import main; sys.exit(main(sys.argv[1:]))"
    stub = subprocess.Popen(
        [str(python), "-c", run_cli, *argv],
        cwd=tmp_path, env={**os.environ, "PYTHONPATH": dependencies},
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert stub.stdout is not None
        ready = stub.stdout.readline()
        if not ready.startswith("sitl: ready"):
            stub.kill()
            raise AssertionError(f"{argv}: no ready line: {ready!r}\n{stub.communicate()[1]}")
    finally:
        if stub.poll() is None:
            stub.send_signal(signal.SIGTERM)
        stub.communicate(timeout=30)
    assert stub.returncode == 0
