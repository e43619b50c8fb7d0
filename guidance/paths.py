"""Where the project's shipped configuration lives (`config/` at the top of the checkout)."""

from __future__ import annotations

from pathlib import Path

CONFIG_DIR = Path(__file__).resolve().parent.parent / "config"
SCENARIO_DIR = CONFIG_DIR / "scenarios"
DEFAULT_CONFIG = CONFIG_DIR / "guidance.toml"
