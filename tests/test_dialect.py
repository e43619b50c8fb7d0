"""The project's reduced MAVLink dialect against pymavlink's full `ardupilotmega`: the messages
it decodes are ArduPilot's, field for field; every other ArduPilot message is known by name
and checked, over a real UDP link; and every dialect name the code uses is defined."""

from __future__ import annotations

import asyncio
import importlib.util
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as full

from guidance.link import Link, open_link
from guidance.link import dialect_generated as generated
from guidance.link import mavlink_dialect as m
from guidance.link.dialect import read_other_messages
from guidance.link.signing import key_from_passphrase
from guidance.tools import make_dialect

ROOT = Path(__file__).resolve().parents[1]
FULL_MAP: dict[int, Any] = full.mavlink_map
DECODED: dict[int, Any] = dict(generated.mavlink_map.items())
"""The generated classes (the map's own entries, not those made for other messages)."""
KEY = key_from_passphrase("dialect")


def test_the_decoded_messages_are_the_spoken_ones_as_ardupilot_defines_them() -> None:
    assert sorted(cls.msgname for cls in DECODED.values()) == sorted(make_dialect.SPOKEN)
    for msg_id, cls in DECODED.items():
        theirs = FULL_MAP[msg_id]
        for attribute in (
            "msgname",
            "fieldnames",
            "ordered_fieldnames",
            "fieldtypes",
            "orders",
            "lengths",
            "array_lengths",
            "crc_extra",
            "instance_field",
        ):
            assert getattr(cls, attribute) == getattr(theirs, attribute), (cls.msgname, attribute)
        assert cls.unpacker.format == theirs.unpacker.format, cls.msgname


def test_every_other_ardupilot_message_is_in_the_table_with_its_crc_extra() -> None:
    others = read_other_messages()
    assert not set(others) & set(DECODED)
    assert set(others) | set(DECODED) == set(FULL_MAP)
    for msg_id, (name, crc_extra) in others.items():
        assert (name, crc_extra) == (FULL_MAP[msg_id].msgname, FULL_MAP[msg_id].crc_extra)
    assert make_dialect.other_messages_table() == make_dialect.OTHER_MESSAGES_TABLE.read_text()


def test_the_enums_kept_are_whole_and_those_the_spoken_messages_name() -> None:
    reduced = make_dialect.reduced_xml(make_dialect.dialect_files())
    expected = {enum.get("name") for enum in reduced.iter("enum")}
    assert set(generated.enums) == expected
    for name, entries in generated.enums.items():
        ours = {value: entry.name for value, entry in entries.items()}
        theirs = {value: entry.name for value, entry in full.enums[name].items()}
        assert ours == theirs, name
    assert "MAV_CMD" in expected
    assert "MAV_FRAME" in expected
    assert len(expected) < len(full.enums) / 4


def dialect_names_used(text: str) -> set[str]:
    """Names used on a dialect module in the project's code (`m.X`, `mavlink_dialect.X`)."""
    return set(re.findall(r"\b(?:m|mavlink_dialect|mavlink)\.([A-Za-z_]\w*)", text))


def test_every_dialect_name_the_code_uses_is_defined() -> None:
    used: dict[str, str] = {}
    for folder in ("guidance", "sitl", "tests", "benchmarks"):
        for path in sorted((ROOT / folder).rglob("*.py")):
            if path.name in {"dialect_generated.py", "forger.py", "test_dialect.py"}:
                continue  # generated; speaking the full dialect; naming what ours lacks
            for name in dialect_names_used(path.read_text(encoding="utf-8")):
                used.setdefault(name, str(path.relative_to(ROOT)))
    dialect_names = {name: where for name, where in used.items() if hasattr(full, name)}
    missing = {name: where for name, where in dialect_names.items() if not hasattr(m, name)}
    assert not missing, (
        f"not in the generated dialect (python -m guidance.tools.make_dialect): {missing}"
    )
    assert len(dialect_names) > 150  # the scan sees the code's names


def test_the_scan_sees_a_name_the_dialect_lacks() -> None:
    assert dialect_names_used("x = m.MAVLink_ahrs2_message(1)\ny = m.MAV_FRAME_LOCAL_NED") == {
        "MAVLink_ahrs2_message",
        "MAV_FRAME_LOCAL_NED",
    }
    assert hasattr(full, "MAVLink_ahrs2_message")
    assert not hasattr(m, "MAVLink_ahrs2_message")


def ahrs2_frame(mav: Any | None = None) -> bytes:
    """An AHRS2 (178) from the full dialect: ArduSub sends it, the project does not decode it."""
    sender = mav or full.MAVLink(None, srcSystem=1, srcComponent=1)
    return bytes(
        full.MAVLink_ahrs2_message(0.1, 0.2, 0.3, 1.5, 470_000_000, 85_000_000).pack(sender)
    )


async def link_pair() -> tuple[Link, Link]:
    server = await open_link("udpin:127.0.0.1:0", 1, 1)
    port = server.transport.local_address[1]  # type: ignore[attr-defined]
    client = await open_link(f"udpout:127.0.0.1:{port}", 1, 191)
    return server, client


async def test_a_message_the_project_does_not_speak_arrives_named_and_checked() -> None:
    server, client = await link_pair()
    try:
        corrupt = bytearray(ahrs2_frame())
        corrupt[-1] ^= 0xFF  # its CRC
        client.send_bytes(bytes(corrupt))
        client.send_bytes(ahrs2_frame())
        client.send(m.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
        first = await asyncio.wait_for(server.recv(), 2.0)
        second = await asyncio.wait_for(server.recv(), 2.0)
        assert first.get_type() == "AHRS2"
        assert first.get_msgId() == 178
        assert (first.get_srcSystem(), first.get_srcComponent()) == (1, 1)
        assert str(first) == "AHRS2 {not decoded}"
        assert second.get_type() == "HEARTBEAT"
        assert second.type == 6
        assert server.stats.rx_messages == 2
        assert server.stats.rx_bad_frames == 1
        assert server.stats.rx_unknown == 0
    finally:
        client.close()
        server.close()


async def test_an_id_no_ardupilot_dialect_defines_is_still_unknown() -> None:
    server, client = await link_pair()
    try:
        frame = bytearray(ahrs2_frame())
        frame[7:10] = (60000).to_bytes(3, "little")  # message id 60000: in no dialect
        client.send_bytes(bytes(frame))
        client.send(m.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
        got = await asyncio.wait_for(server.recv(), 2.0)
        assert got.get_type() == "HEARTBEAT"
        assert server.stats.rx_unknown == 1
    finally:
        client.close()
        server.close()


@pytest.mark.parametrize("signed_with", [KEY, key_from_passphrase("someone else"), None])
async def test_signing_applies_to_the_messages_known_by_name(signed_with: bytes | None) -> None:
    server, client = await link_pair()
    server.enable_signing(KEY)
    try:
        sender = full.MAVLink(None, srcSystem=1, srcComponent=1)
        if signed_with is not None:
            sender.signing.secret_key = signed_with
            sender.signing.sign_outgoing = True
            sender.signing.timestamp = server.mav.signing.timestamp + 100
        client.send_bytes(ahrs2_frame(sender))
        client.enable_signing(KEY)
        client.send(m.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
        got = await asyncio.wait_for(server.recv(), 2.0)
        stats = server.stats
        if signed_with == KEY:
            assert got.get_type() == "AHRS2"
        else:
            assert got.get_type() == "HEARTBEAT"
            assert stats.rx_messages == 1
            rejected = stats.rx_unsigned_rejected if signed_with is None else stats.rx_bad_signature
            assert rejected == 1
    finally:
        client.close()
        server.close()


def test_the_daemon_does_not_load_the_full_dialect() -> None:
    probe = (
        "import sys\n"
        "import guidance.commands.run, guidance.service, guidance.telemetry\n"
        "print(sorted(n for n in sys.modules if n.startswith('pymavlink.dialects')))\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, timeout=60, check=True
    )
    assert result.stdout.strip() == "[]"


def test_the_tool_writes_the_same_dialect_again(tmp_path: Path) -> None:
    module, table = tmp_path / "dialect_generated.py", tmp_path / "other_messages.tsv"
    make_dialect.generate(module, table)
    assert table.read_text() == make_dialect.OTHER_MESSAGES_TABLE.read_text()
    spec = importlib.util.spec_from_file_location("regenerated_dialect", module)
    assert spec is not None and spec.loader is not None
    regenerated = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(regenerated)
    assert {i: (c.msgname, c.crc_extra) for i, c in regenerated.mavlink_map.items()} == {
        i: (c.msgname, c.crc_extra) for i, c in DECODED.items()
    }
    assert set(regenerated.enums) == set(generated.enums)
    assert module.read_text().startswith("# Generated by `python -m guidance.tools.make_dialect`")
