"""A config as the TOML file a benchmark's launch reads."""

from __future__ import annotations

from swarm import config as cfg


def config_toml(config: cfg.Config) -> str:
    """TOML text of ``config`` (:func:`swarm.config.dumps`), checked to parse back into it."""
    text = cfg.dumps(config)
    if cfg.parse_config(text, "<benchmark>") != config:
        raise RuntimeError(f"config {config.name!r} did not survive the TOML round trip")
    return text
