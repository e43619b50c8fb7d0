"""The MAVLink dialect every link speaks: ArduPilot's `ardupilotmega`, MAVLink 2, reduced to
the messages the project speaks.

`dialect_generated` is pymavlink's generated module (mavgen's own code, written by
`python -m guidance.tools.make_dialect`) for the messages the project reads or sends: their
classes and the named constants of their enums (`mavlink_dialect.MAV_FRAME_LOCAL_NED`). Every
other message of ArduPilot's dialect (`other_messages.tsv`) is known to the parser too: it is
checked like the rest (CRC, signature) and arrives as a message of its own name whose fields
are not decoded. A message of an id no ArduPilot dialect defines is still `UNKNOWN_<id>`.
The full `ardupilotmega` module would cost a daemon 7.5 MB and 33-41 ms of its start-up for
messages it never reads (BENCHMARKS.md, section 4).
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Any, ClassVar

from guidance.link import dialect_generated

MavMessage = Any
"""A pymavlink message object (`mavlink_dialect.MAVLink_message`); pymavlink ships no types."""

OTHER_MESSAGES_TABLE = Path(__file__).with_name("other_messages.tsv")


def read_other_messages(path: Path = OTHER_MESSAGES_TABLE) -> dict[int, tuple[str, int]]:
    """`other_messages.tsv`: message id -> (name, CRC extra)."""
    table: dict[int, tuple[str, int]] = {}
    for line in path.read_text(encoding="utf-8").splitlines()[1:]:
        msg_id, name, crc_extra = line.split("\t")
        table[int(msg_id)] = (name, int(crc_extra))
    return table


def undecoded_message_type(msg_id: int, name: str, crc_extra: int) -> type[Any]:
    """A message class for a message the project does not speak: pymavlink's decoder checks
    its CRC with `crc_extra` and its signature, and builds it without fields."""
    base: Any = dialect_generated.MAVLink_message

    class Undecoded(base):  # type: ignore[misc]
        id = msg_id
        msgname = name
        fieldnames: ClassVar[list[str]] = []
        ordered_fieldnames: ClassVar[list[str]] = []
        fieldtypes: ClassVar[list[str]] = []
        orders: ClassVar[list[int]] = [0]
        lengths: ClassVar[list[int]] = [1]
        array_lengths: ClassVar[list[int]] = [0]
        unpacker = struct.Struct("<0s")
        instance_field = None
        instance_offset = -1

        def __init__(self, _no_fields: bytes = b"") -> None:
            base.__init__(self, msg_id, name)
            self._fieldnames: list[str] = []
            self._instance_field = None
            self._instance_offset = -1

        def __str__(self) -> str:
            return f"{name} {{not decoded}}"

    Undecoded.crc_extra = crc_extra
    Undecoded.__name__ = Undecoded.__qualname__ = f"MAVLink_{name.lower()}_message"
    return Undecoded


class KnownMessages(dict[int, Any]):
    """The decoder's map of message ids to classes: the generated ones, and a class for each
    of ArduPilot's other messages made the first time one arrives."""

    def __init__(self, decoded: dict[int, Any], others: dict[int, tuple[str, int]]) -> None:
        super().__init__(decoded)
        self._others = others

    def __contains__(self, msg_id: object) -> bool:
        return dict.__contains__(self, msg_id) or msg_id in self._others

    def __missing__(self, msg_id: int) -> Any:
        name, crc_extra = self._others[msg_id]
        message_type = undecoded_message_type(msg_id, name, crc_extra)
        self[msg_id] = message_type
        return message_type


dialect_generated.mavlink_map = KnownMessages(dialect_generated.mavlink_map, read_other_messages())

mavlink_dialect: Any = dialect_generated
"""The dialect module, for message classes and constants."""
