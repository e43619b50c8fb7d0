"""The BlueOS extension's Dockerfile (deploy/blueos/Dockerfile): its LABELs are what BlueOS's
extension manager reads (version, permissions as Docker's container-create options, authors,
company, type, tags, readme, links, requirements), so each is parsed as Docker would and
checked: JSON where BlueOS wants JSON, the page's port binding equal to the port the CMD
serves it on, the version equal to the package's."""

from __future__ import annotations

import json
import re
import tomllib
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DOCKERFILE = REPO / "deploy" / "blueos" / "Dockerfile"
ENTRY = REPO / "deploy" / "blueos" / "start.sh"
EXTENSION_TYPES = {"device-integration", "example", "tool", "other"}
"""The primary categories BlueOS's extension repository accepts for `type`."""


def instructions(text: str) -> list[tuple[str, str]]:
    """(INSTRUCTION, rest) of a Dockerfile: comments dropped, continuations joined."""
    found, pending = [], ""
    for line in text.splitlines():
        if not pending and (not line.strip() or line.lstrip().startswith("#")):
            continue
        if line.endswith("\\"):
            pending += line[:-1]
            continue
        whole, pending = pending + line, ""
        keyword, _, rest = whole.strip().partition(" ")
        found.append((keyword.upper(), rest.strip()))
    return found


def words(text: str, variables: dict[str, str]) -> list[str]:
    """Docker's word splitting of a LABEL or ARG: single quotes literal, double quotes with
    backslash escapes and $NAME / ${NAME} expansion, as Docker's shell lexer does."""
    result, word, i, quoted = [], "", 0, False

    def expand(at: int) -> tuple[str, int]:
        braced = re.match(r"\$\{(\w+)\}", text[at:]) or re.match(r"\$(\w+)", text[at:])
        if not braced:
            return "$", at + 1
        return variables.get(braced.group(1), ""), at + braced.end()

    while i < len(text):
        char = text[i]
        if char == "'":
            end = text.index("'", i + 1)
            word, i, quoted = word + text[i + 1 : end], end + 1, True
        elif char == '"':
            i, quoted = i + 1, True
            while text[i] != '"':
                if text[i] == "\\" and text[i + 1] in '"\\$':
                    word, i = word + text[i + 1], i + 2
                elif text[i] == "$":
                    value, i = expand(i)
                    word += value
                else:
                    word, i = word + text[i], i + 1
            i += 1
        elif char.isspace():
            if word or quoted:
                result.append(word)
            word, i, quoted = "", i + 1, False
        elif char == "$":
            value, i = expand(i)
            word += value
        else:
            word, i = word + char, i + 1
    if word or quoted:
        result.append(word)
    return result


def dockerfile() -> tuple[dict[str, str], list[str], list[str]]:
    """The LABELs (as Docker would store them), the CMD and the ENTRYPOINT."""
    variables: dict[str, str] = {}
    labels: dict[str, str] = {}
    cmd: list[str] = []
    entrypoint: list[str] = []
    for keyword, rest in instructions(DOCKERFILE.read_text(encoding="utf-8")):
        if keyword == "ARG":
            name, _, default = words(rest, variables)[0].partition("=")
            variables[name] = default
        elif keyword == "LABEL":
            for word in words(rest, variables):
                key, equals, value = word.partition("=")
                assert equals, f"LABEL {rest[:40]}... is not KEY=VALUE"
                labels[key] = value
        elif keyword == "CMD":
            cmd = json.loads(rest)
        elif keyword == "ENTRYPOINT":
            entrypoint = json.loads(rest)
    return labels, cmd, entrypoint


def test_the_word_splitting_follows_dockers_quoting() -> None:
    variables = {"URL": "https://example.com/x"}
    assert words('a=\'{"k": 1}\' b="${URL}/r" c=$URL', variables) == [
        'a={"k": 1}',
        "b=https://example.com/x/r",
        "c=https://example.com/x",
    ]
    assert words("'$URL'", variables) == ["$URL"]  # single quotes: no expansion


def test_the_labels_are_what_blueos_reads() -> None:
    labels, _, _ = dockerfile()
    assert {
        "version",
        "permissions",
        "authors",
        "company",
        "type",
        "tags",
        "readme",
        "links",
        "requirements",
    } <= set(labels)
    package = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    assert labels["version"] == package["version"]
    assert re.fullmatch(r"\d+\.\d+\.\d+", labels["version"])  # semver, as BlueOS expects
    authors = json.loads(labels["authors"])
    assert authors and all({"name", "email"} <= set(a) for a in authors)
    company = json.loads(labels["company"])
    assert {"about", "name", "email"} <= set(company)
    assert labels["type"] in EXTENSION_TYPES
    tags = json.loads(labels["tags"])
    assert 0 < len(tags) <= 10 and all(re.fullmatch(r"[a-z0-9-]+", t) for t in tags)
    assert labels["readme"].startswith("https://") and labels["readme"].endswith(".md")
    links = json.loads(labels["links"])
    assert links and all(str(url).startswith("https://") for url in links.values())
    assert re.fullmatch(r"core >= \d+(\.\d+)*", labels["requirements"])


def test_the_permissions_bind_the_port_the_page_is_served_on() -> None:
    labels, cmd, entrypoint = dockerfile()
    permissions = json.loads(labels["permissions"])
    assert cmd[:3] == ["guidance", "web", "--listen"]
    _, _, port = cmd[cmd.index("--listen") + 1].rpartition(":")
    assert port.isdigit()
    exposed = f"{port}/tcp"
    assert permissions["ExposedPorts"] == {exposed: {}}
    host_config = permissions["HostConfig"]
    assert host_config["PortBindings"] == {exposed: [{"HostPort": port}]}
    # BlueOS's MAVLink endpoint and the service's zenoh are on the host's loopback.
    assert host_config["NetworkMode"] == "host"
    assert all(re.fullmatch(r"/[^:]+:/[^:]+", bind) for bind in host_config["Binds"])
    assert f"EXPOSE {exposed}" in DOCKERFILE.read_text(encoding="utf-8")
    assert entrypoint == ["/usr/local/bin/guidance-blueos"]
    assert "guidance run --config" in ENTRY.read_text(encoding="utf-8")


@pytest.mark.parametrize("arg", ["BASE_IMAGE", "SOURCE_URL"])
def test_the_base_image_and_the_source_are_build_arguments(arg: str) -> None:
    args = [rest for keyword, rest in instructions(DOCKERFILE.read_text()) if keyword == "ARG"]
    assert any(a.startswith(f"{arg}=") for a in args)
    if arg == "BASE_IMAGE":
        assert args[0] == "BASE_IMAGE=debian:bookworm-slim"
        assert "FROM ${BASE_IMAGE}" in DOCKERFILE.read_text()
