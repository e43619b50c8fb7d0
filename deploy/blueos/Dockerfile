# The guidance service (`guidance run`) and its live page (`guidance web`) as a BlueOS
# extension. Build from the top of the checkout:
#
#   docker build -f deploy/blueos/Dockerfile -t uuv-guidance:0.1.0 .
#
# BASE_IMAGE is any Debian bookworm image with apt (python3 3.11); SOURCE_URL is where the
# extension's README and source are published (BlueOS shows the README from it).
ARG BASE_IMAGE=debian:bookworm-slim
FROM ${BASE_IMAGE}

ARG SOURCE_URL=https://example.com/uuv-guidance

RUN apt-get update \
 && apt-get install -y --no-install-recommends python3 python3-venv \
 && rm -rf /var/lib/apt/lists/*

COPY pyproject.toml README.md /src/
COPY guidance /src/guidance
COPY sitl /src/sitl
COPY config /src/config
# The daemon's dependencies only (no tools extra): the page needs nothing more.
RUN python3 -m venv /opt/guidance \
 && /opt/guidance/bin/pip install --no-cache-dir /src \
 && rm -rf /src
COPY deploy/blueos/start.sh /usr/local/bin/guidance-blueos
RUN chmod 0755 /usr/local/bin/guidance-blueos
ENV PATH=/opt/guidance/bin:$PATH PYTHONUNBUFFERED=1

# The page is served on 8090 on the vehicle's network (the container shares the host's
# network, as BlueOS's MAVLink endpoints are on its loopback); telemetry stays on loopback.
EXPOSE 8090/tcp

LABEL version="0.1.0"
LABEL permissions='{\
  "ExposedPorts": {\
    "8090/tcp": {}\
  },\
  "HostConfig": {\
    "NetworkMode": "host",\
    "Binds": ["/usr/blueos/extensions/uuv-guidance:/config"],\
    "PortBindings": {\
      "8090/tcp": [{"HostPort": "8090"}]\
    }\
  }\
}'
LABEL authors='[\
  {"name": "uuv-guidance maintainers", "email": "maintainers@example.com"}\
]'
LABEL company='{\
  "about": "Bio-inspired sliding-mode trajectory tracking for ArduSub vehicles",\
  "name": "uuv-guidance",\
  "email": "maintainers@example.com"\
}'
LABEL type="tool"
LABEL tags='["navigation", "guidance", "telemetry", "zenoh"]'
LABEL readme="${SOURCE_URL}/raw/{tag}/docs/blueos.md"
LABEL links="{\"source\": \"${SOURCE_URL}\", \"documentation\": \"${SOURCE_URL}/blob/{tag}/docs/blueos.md\"}"
LABEL requirements="core >= 1.1"

ENTRYPOINT ["/usr/local/bin/guidance-blueos"]
CMD ["guidance", "web", "--listen", "0.0.0.0:8090"]
