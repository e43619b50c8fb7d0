"""Telemetry over Eclipse Zenoh: the `[telemetry]` table (`config`), key names and the checks
that need no zenoh (`keys`), the schema (`schema`), sessions opened the project's way
(`session`), the service's publisher (`publisher`) and its zenoh side (`outlet`), the
subscriber of `guidance watch` and `guidance record` (`subscriber`) and recordings
(`recording`).

Imports nothing else of the project; the configuration, the service and the tools import it.
"""
