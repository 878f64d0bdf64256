"""Entry-point registry for every pluggable kind of component.

Built-ins and third-party plugins register the same way, as Python entry points, one group
per kind (``l2o.samplers``, ``l2o.dynamics``, ``l2o.costs``, ``l2o.updates``, ``l2o.tasks``,
``l2o.trainers``). The registry is

* lazy: entry points are listed on first use and a plugin's module is imported only when its
  name is asked for;
* cached: each group is listed once and each plugin loaded once per process;
* forgiving: a plugin that fails to import is reported by name with its error (a warning),
  and the others keep working;
* deterministic: when two distributions claim one name, a warning names both and the
  alphabetically first distribution wins (so a run never depends on install order);
* helpful: an unknown name raises :class:`UnknownPluginError` listing the installed names.

Example:
    >>> from l2o.registry import available, load
    >>> "mppi" in available("updates")
    True
    >>> load("updates", "mppi").__name__
    'MPPIUpdate'
"""

from __future__ import annotations

import logging
import warnings
from dataclasses import dataclass
from functools import cache
from importlib.metadata import EntryPoint, entry_points

logger = logging.getLogger(__name__)

#: Short kind name -> entry-point group.
GROUPS: dict[str, str] = {
    "samplers": "l2o.samplers",
    "dynamics": "l2o.dynamics",
    "costs": "l2o.costs",
    "updates": "l2o.updates",
    "tasks": "l2o.tasks",
    "trainers": "l2o.trainers",
}


class UnknownPluginError(KeyError):
    """A name that no installed plugin of that kind provides."""

    def __init__(self, kind: str, name: str, installed: list[str]):
        self.kind, self.name, self.installed = kind, name, installed
        choices = ", ".join(installed) if installed else "(none installed)"
        singular = {"dynamics": "dynamics", "kinds": "kind"}.get(kind, kind.removesuffix("s"))
        super().__init__(f"unknown {singular} {name!r}; installed: {choices}")

    def __str__(self) -> str:  # KeyError would repr() the message
        return self.args[0]


class PluginLoadError(ImportError):
    """A plugin was found but its module failed to import."""


@dataclass(frozen=True)
class PluginInfo:
    """One registered plugin: its name, where it points, and which distribution ships it."""

    kind: str
    name: str
    value: str
    distribution: str
    version: str


def _group(kind: str) -> str:
    if kind not in GROUPS:
        raise UnknownPluginError("kinds", kind, sorted(GROUPS))
    return GROUPS[kind]


def _distribution_of(ep: EntryPoint) -> tuple[str, str]:
    dist = getattr(ep, "dist", None)
    if dist is None:
        return "<unknown>", ""
    return dist.metadata["Name"], dist.version


@cache
def _entry_points(kind: str) -> dict[str, tuple[EntryPoint, PluginInfo]]:
    """All entry points of a kind, one per name, duplicates resolved deterministically."""
    found: dict[str, list[tuple[EntryPoint, PluginInfo]]] = {}
    for ep in entry_points(group=_group(kind)):
        dist, version = _distribution_of(ep)
        info = PluginInfo(kind, ep.name, ep.value, dist, version)
        found.setdefault(ep.name, []).append((ep, info))
    chosen: dict[str, tuple[EntryPoint, PluginInfo]] = {}
    for name, candidates in found.items():
        # The same distribution may be seen twice (e.g. an editable install on two paths).
        unique = {(info.distribution, info.value): (ep, info) for ep, info in candidates}
        ordered = sorted(unique.values(), key=lambda c: (c[1].distribution, c[1].value))
        if len({info.distribution for _, info in ordered}) > 1:
            winner = ordered[0][1]
            others = ", ".join(f"{i.distribution} ({i.value})" for _, i in ordered[1:])
            warnings.warn(
                f"{kind} plugin {name!r} is registered by several distributions; using "
                f"{winner.distribution} ({winner.value}), ignoring {others}",
                stacklevel=2,
            )
        chosen[name] = ordered[0]
    return dict(sorted(chosen.items()))


def available(kind: str) -> list[str]:
    """Sorted names of the installed plugins of one kind (nothing is imported)."""
    return list(_entry_points(kind))


def plugins(kind: str | None = None) -> list[PluginInfo]:
    """Metadata of every installed plugin, optionally of one kind (nothing is imported)."""
    kinds = [kind] if kind else list(GROUPS)
    return [info for k in kinds for _, info in _entry_points(k).values()]


@cache
def load(kind: str, name: str):
    """Import and return the object registered as ``name`` in ``kind``'s group.

    Raises:
        UnknownPluginError: no installed plugin has that name (the message lists them).
        PluginLoadError: the plugin exists but failed to import (the message names it).
    """
    eps = _entry_points(kind)
    if name not in eps:
        raise UnknownPluginError(kind, name, list(eps))
    ep, info = eps[name]
    try:
        return ep.load()
    except Exception as exc:  # any failure inside a plugin must not look like ours
        raise PluginLoadError(
            f"{kind} plugin {name!r} from {info.distribution} ({info.value}) failed to load: "
            f"{type(exc).__name__}: {exc}"
        ) from exc


def load_all(kind: str) -> dict[str, object]:
    """Load every plugin of a kind; one that fails is warned about by name and skipped."""
    loaded = {}
    for name in available(kind):
        try:
            loaded[name] = load(kind, name)
        except PluginLoadError as exc:
            warnings.warn(str(exc), stacklevel=2)
    return loaded


def clear_cache() -> None:
    """Forget what was listed and loaded (after installing a plugin in a running process)."""
    _entry_points.cache_clear()
    load.cache_clear()
