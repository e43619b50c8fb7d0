"""The zenoh side of the service's telemetry publisher: one session, a publisher per message
kind, the queryable that answers `get` with the latest message of each kind, and the
liveliness token (the key expressions: `guidance.telemetry.publisher`).

`Outlet.open` touches nothing but its arguments, so it can run in a worker thread while the
control loop goes on; the publisher imports this module only when it opens its session.
"""

from __future__ import annotations

from collections.abc import Mapping

import zenoh

from guidance.telemetry.config import TelemetryConfig
from guidance.telemetry.keys import base_key
from guidance.telemetry.session import (
    ZenohStartError,
    close_session,
    describe_error,
    open_session,
    undeclare,
)

_JSON = zenoh.Encoding.APPLICATION_JSON


class Outlet:
    """An open session with the publisher's declarations. Use `Outlet.open`."""

    def __init__(
        self,
        session: zenoh.Session,
        config: TelemetryConfig,
        keys: Mapping[str, str],
        latest: Mapping[str, bytes],
    ) -> None:
        self._session = session
        self._latest = latest
        self._keys = keys
        self._publishers = {
            kind: session.declare_publisher(
                key,
                encoding=_JSON,
                congestion_control=zenoh.CongestionControl.DROP,
                priority=zenoh.Priority.DATA if kind == "state" else zenoh.Priority.DATA_HIGH,
            )
            for kind, key in self._keys.items()
        }
        base = base_key(config.prefix, config.vehicle)
        self._queryable = session.declare_queryable(f"{base}/**", self._answer)
        self._token = session.liveliness().declare_token(base)

    @classmethod
    def open(
        cls, config: TelemetryConfig, keys: Mapping[str, str], latest: Mapping[str, bytes]
    ) -> Outlet:
        """Open the session and declare a publisher on each of `keys` (message kind -> key
        expression); `ZenohStartError` says why it could not. The queryable answers from
        `latest`, the publisher's own record of the last message of each kind."""
        try:
            session = open_session(config.mode, config.listen, config.connect)
        except ZenohStartError as exc:
            raise ZenohStartError(f"zenoh cannot start: {exc}") from None
        try:
            return cls(session, config, keys, latest)
        except zenoh.ZError as exc:
            close_session(session)
            base = base_key(config.prefix, config.vehicle)
            raise ZenohStartError(f"cannot declare {base}: {describe_error(exc)}") from None

    def put(self, kind: str, data: bytes) -> str | None:
        """Publish `data` as a message of `kind`: None, or why zenoh refused it."""
        try:
            self._publishers[kind].put(data)
        except zenoh.ZError as exc:
            return describe_error(exc)
        return None

    def has_subscribers(self, kind: str) -> bool:
        """Whether any subscriber on the network matches the key of `kind`."""
        # zenoh's stub says bool; at run time it is a MatchingStatus (always truthy).
        status: object = self._publishers[kind].matching_status
        return isinstance(status, zenoh.MatchingStatus) and status.matching

    def _answer(self, query: zenoh.Query) -> None:
        """Queryable callback (a zenoh thread): reply with the latest message of each kind."""
        for kind, data in list(self._latest.items()):
            key = self._keys[kind]
            if query.key_expr.intersects(key):
                try:
                    query.reply(key, data, encoding=_JSON)
                except zenoh.ZError:
                    return

    def close(self) -> None:
        """Undeclare the liveliness token and close the session."""
        undeclare(self._token)
        close_session(self._session)
