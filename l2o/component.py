"""What every pluggable component shares: a ``Config`` dataclass and construction from specs."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, ClassVar

from l2o import registry
from l2o.config import ConfigError, build


@dataclasses.dataclass
class EmptyConfig:
    """A component without parameters."""


class Component:
    """Base of samplers, dynamics, costs, update rules, tasks and trainers.

    Subclasses set ``Config`` to a dataclass whose fields (each with a docstring) are the
    component's parameters and defaults, and ``kind`` to their registry kind.
    """

    kind: ClassVar[str] = ""
    Config: ClassVar[type] = EmptyConfig

    @classmethod
    def make_config(cls, params: Mapping[str, Any] | None = None, prefix: str = "") -> Any:
        """Check ``params`` against :attr:`Config` and return the dataclass instance."""
        return build(cls.Config, params or {}, prefix=prefix or cls.__name__)


def split_spec(spec: Mapping[str, Any] | str, kind: str, key: str) -> tuple[str, dict]:
    """``{"name": "halton", "scramble": True}`` -> ("halton", {"scramble": True})."""
    if isinstance(spec, str):
        return spec, {}
    if not isinstance(spec, Mapping):
        raise ConfigError(f"{key}: expected a mapping with a 'name', got {spec!r}")
    if "name" not in spec:
        choices = ", ".join(registry.available(kind))
        raise ConfigError(f"{key}: missing 'name'; installed {kind}: {choices}")
    params = {k: v for k, v in spec.items() if k != "name"}
    return spec["name"], params


def resolve(kind: str, spec: Mapping[str, Any] | str, key: str) -> tuple[type, Any]:
    """Look a spec's name up in the registry and check its params; returns (class, config)."""
    name, params = split_spec(spec, kind, key)
    if not isinstance(name, str):
        raise ConfigError(f"{key}.name: expected a string, got {name!r}")
    try:
        cls = registry.load(kind, name)
    except registry.UnknownPluginError as exc:
        raise ConfigError(f"{key}.name: {exc}") from None
    except registry.PluginLoadError as exc:
        raise ConfigError(f"{key}.name: {exc}") from None
    config = cls.make_config(params, prefix=key) if hasattr(cls, "make_config") else params
    return cls, config
