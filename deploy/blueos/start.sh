#!/bin/bash
# The BlueOS extension's entry point: the guidance service on /config/guidance.toml (written
# from the shipped defaults on first start, linked to BlueOS's MAVLink TCP endpoint), and
# beside it the command given as arguments (the image's CMD: the live page). When either
# stops, the other is stopped and the container exits with the first one's status, so
# BlueOS restarts them together.
set -euo pipefail

CONFIG_DIR=${GUIDANCE_CONFIG_DIR:-/config}
CONFIG="$CONFIG_DIR/guidance.toml"
SHIPPED=/opt/guidance/share/uuv-guidance/config/guidance.toml
if [ ! -f "$CONFIG" ]; then
  mkdir -p "$CONFIG_DIR"
  sed 's|^link = .*|link = "tcp:127.0.0.1:5777"|' "$SHIPPED" > "$CONFIG"
  echo "guidance-blueos: wrote $CONFIG from the shipped defaults (edit it and restart)"
fi

guidance run --config "$CONFIG" &
service=$!
"$@" &
page=$!
stopping=0
trap 'stopping=1; kill -TERM "$service" "$page" 2>/dev/null || true' TERM INT

status=0
wait -n "$service" "$page" || status=$?
kill -TERM "$service" "$page" 2>/dev/null || true
wait "$service" "$page" 2>/dev/null || true
if [ "$stopping" = 1 ]; then
  exit 0  # stopped by BlueOS (docker stop): both were asked to stop
fi
exit "$status"
