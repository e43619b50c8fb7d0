"""What ground stations ask the stub at connect, answered as a real ArduSub SITL answers it:
the parameter protocol (list, read, set), home position, and REQUEST_DATA_STREAM with
ArduPilot's semantics (it overrides SET_MESSAGE_INTERVAL). Over real loopback UDP and TCP."""

from __future__ import annotations

import pytest
from sitl_helpers import running, stub_config

from guidance.link import mavlink_dialect as m
from sitl.client import Client
from sitl.config import DEFAULT_LINKS, shifted_links
from sitl.parameters import ARDUSUB_DEFAULTS, ParameterTable, as_type

LPN = m.MAVLINK_MSG_ID_LOCAL_POSITION_NED
ATTITUDE = m.MAVLINK_MSG_ID_ATTITUDE


def _name(msg: object) -> str:
    return str(getattr(msg, "param_id", "")).rstrip("\x00")


async def _rate_hz(client: Client, kind: str, duration_s: float = 1.0) -> float:
    await client.collect(0.3)  # the interval just asked for takes over
    received = await client.collect(duration_s)
    return sum(1 for msg in received if msg.get_type() == kind) / duration_s


async def test_a_parameter_list_is_every_parameter_once_with_index_and_count() -> None:
    async with running(stub_config(speedup=4.0)) as (_sim, gcs):
        gcs.send(m.MAVLink_param_request_list_message(1, 1))
        received = [msg for msg in await gcs.collect(1.0) if msg.get_type() == "PARAM_VALUE"]
        assert [_name(msg) for msg in received] == [name for name, _, _ in ARDUSUB_DEFAULTS]
        assert {msg.param_count for msg in received} == {len(ARDUSUB_DEFAULTS)}
        assert [msg.param_index for msg in received] == list(range(len(ARDUSUB_DEFAULTS)))
        by_name = {_name(msg): msg for msg in received}
        assert by_name["WPNAV_SPEED"].param_value == pytest.approx(100.0)
        assert by_name["WPNAV_SPEED"].param_type == m.MAV_PARAM_TYPE_REAL32
        assert by_name["MAV_SYSID"].param_value == 1.0
        assert by_name["MAV_SYSID"].param_type == m.MAV_PARAM_TYPE_INT16


async def test_parameters_read_by_name_and_index_and_unknown_ones_get_no_answer() -> None:
    async with running(stub_config(speedup=4.0)) as (_sim, gcs):
        gcs.send(m.MAVLink_param_request_read_message(1, 1, b"FS_GCS_ENABLE", -1))
        reply = await gcs.wait_for("PARAM_VALUE")
        assert (_name(reply), reply.param_value) == ("FS_GCS_ENABLE", 2.0)
        gcs.send(m.MAVLink_param_request_read_message(1, 1, b"", 0))
        reply = await gcs.wait_for("PARAM_VALUE")
        assert (_name(reply), reply.param_index) == (ARDUSUB_DEFAULTS[0][0], 0)
        gcs.send(m.MAVLink_param_request_read_message(1, 1, b"NO_SUCH_PARAM", -1))
        gcs.send(m.MAVLink_param_request_read_message(1, 1, b"", 10_000))
        later = await gcs.collect(0.5)
        assert not [msg for msg in later if msg.get_type() == "PARAM_VALUE"]


async def test_a_parameter_set_is_stored_as_its_type_and_confirmed_on_every_link() -> None:
    async with running(stub_config(speedup=4.0)) as (sim, gcs):
        other = await Client.connect(sim.bound_addresses[1])
        try:
            await other.wait_for("HEARTBEAT")
            gcs.send(m.MAVLink_param_set_message(1, 1, b"WPNAV_SPEED", 35.5, 9))
            confirmed = await gcs.wait_for("PARAM_VALUE", lambda msg: _name(msg) == "WPNAV_SPEED")
            assert confirmed.param_value == pytest.approx(35.5)
            seen = await other.wait_for("PARAM_VALUE", lambda msg: _name(msg) == "WPNAV_SPEED")
            assert seen.param_value == pytest.approx(35.5)
            gcs.send(m.MAVLink_param_set_message(1, 1, b"FS_GCS_ENABLE", 2.996, 2))
            confirmed = await gcs.wait_for("PARAM_VALUE", lambda msg: _name(msg) == "FS_GCS_ENABLE")
            assert confirmed.param_value == 3.0  # ArduPilot: +0.01, then towards zero
            gcs.send(m.MAVLink_param_set_message(1, 1, b"NO_SUCH_PARAM", 1.0, 9))
            gcs.send(m.MAVLink_param_set_message(1, 1, b"WPNAV_SPEED", float("nan"), 9))
            later = await gcs.collect(0.5)
            assert not [msg for msg in later if msg.get_type() == "PARAM_VALUE"]
            assert sim.parameters.value("WPNAV_SPEED") == pytest.approx(35.5)
            assert sim.unhandled["PARAM_SET NO_SUCH_PARAM"] == 1
            assert sim.bad_input.counts["malformed parameter"] == 1
        finally:
            other.close()


def test_integer_parameters_are_converted_as_ardupilot_converts_them() -> None:
    assert as_type(2.4, m.MAV_PARAM_TYPE_INT8) == 2.0
    assert as_type(-2.995, m.MAV_PARAM_TYPE_INT8) == -3.0
    assert as_type(1000.0, m.MAV_PARAM_TYPE_INT8) == 127.0
    assert as_type(-1e12, m.MAV_PARAM_TYPE_INT32) == -(2.0**31)
    assert as_type(0.125, m.MAV_PARAM_TYPE_REAL32) == 0.125
    assert ParameterTable(sysid=7).value("MAV_SYSID") == 7.0


async def test_home_position_is_sent_on_request_and_refused_before_home_is_set() -> None:
    async with running(stub_config(speedup=4.0)) as (sim, gcs):
        ack = await gcs.command(m.MAV_CMD_GET_HOME_POSITION)
        assert ack.result == m.MAV_RESULT_ACCEPTED
        home = await gcs.wait_for("HOME_POSITION")
        assert home.latitude == round(sim.config.origin.lat_deg * 1e7)
    async with running(stub_config(speedup=4.0, set_origin=False)) as (_sim, gcs):
        ack = await gcs.command(m.MAV_CMD_GET_HOME_POSITION)
        assert ack.result == m.MAV_RESULT_FAILED


async def test_request_data_stream_overrides_the_message_interval_as_on_ardusub() -> None:
    async with running(stub_config(speedup=1.0)) as (sim, gcs):
        assert await gcs.stream(LPN, 50.0) == m.MAV_RESULT_ACCEPTED
        assert await gcs.stream(ATTITUDE, 50.0) == m.MAV_RESULT_ACCEPTED
        assert await _rate_hz(gcs, "LOCAL_POSITION_NED") >= 40.0
        # MAVProxy's default: every stream at 4 Hz. LOCAL_POSITION_NED is in POSITION.
        gcs.send(m.MAVLink_request_data_stream_message(1, 1, m.MAV_DATA_STREAM_ALL, 4, 1))
        assert 2.0 <= await _rate_hz(gcs, "LOCAL_POSITION_NED", 2.0) <= 6.0
        assert sim.parameters.value("MAV1_POSITION") == 4.0
        assert sim.parameters.value("MAV2_POSITION") == 0.0  # only the link it came on
        # One group: POSITION stopped, EXTRA1 (ATTITUDE) untouched.
        assert await gcs.stream(ATTITUDE, 50.0) == m.MAV_RESULT_ACCEPTED
        gcs.send(m.MAVLink_request_data_stream_message(1, 1, m.MAV_DATA_STREAM_POSITION, 0, 0))
        await gcs.collect(0.3)
        received = await gcs.collect(1.0)
        kinds = [msg.get_type() for msg in received]
        assert kinds.count("LOCAL_POSITION_NED") == 0
        assert kinds.count("GLOBAL_POSITION_INT") == 0
        assert kinds.count("ATTITUDE") >= 40
        # SET_MESSAGE_INTERVAL again wins until the next stream request.
        assert await gcs.stream(LPN, 50.0) == m.MAV_RESULT_ACCEPTED
        assert await _rate_hz(gcs, "LOCAL_POSITION_NED") >= 40.0
        gcs.send(m.MAVLink_request_data_stream_message(1, 1, 99, 4, 1))  # no such group
        gcs.send(m.MAVLink_request_data_stream_message(1, 1, m.MAV_DATA_STREAM_ALL, 4, 7))
        assert await _rate_hz(gcs, "LOCAL_POSITION_NED") >= 40.0


def test_the_default_ports_leave_room_for_a_real_ardupilot_sitl() -> None:
    """ArduPilot's SITL instance N serves TCP 5760 + 10 N, 5762 + 10 N, 5763 + 10 N."""
    sitl_ports = {base + 10 * n for n in range(10) for base in (5760, 5762, 5763)}
    for instance in range(3):
        for url in shifted_links(DEFAULT_LINKS, instance):
            scheme, _, port = url.rpartition(":")
            if scheme.startswith("tcp"):
                assert int(port) not in sitl_ports, url
