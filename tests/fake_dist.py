"""Install throwaway plugin distributions on a temporary sys.path entry (no pip needed).

A ``<name>-<version>.dist-info`` folder with METADATA and entry_points.txt is exactly what
``importlib.metadata`` finds for an installed distribution, so the registry sees these
plugins as it would see ones installed by pip.
"""

from __future__ import annotations

import sys
from pathlib import Path

from l2o import registry


def install_distribution(
    root: Path,
    name: str,
    entry_points: dict[str, dict[str, str]],
    modules: dict[str, str] | None = None,
    version: str = "0.0.1",
    monkeypatch=None,
) -> Path:
    """Write modules and a dist-info under ``root``, put ``root`` on sys.path, clear the
    registry's cache. With ``monkeypatch`` the path and modules are undone after the test."""
    root.mkdir(parents=True, exist_ok=True)
    for module, source in (modules or {}).items():
        (root / f"{module}.py").write_text(source)
        if monkeypatch is not None:
            monkeypatch.delitem(sys.modules, module, raising=False)
    info = root / f"{name.replace('-', '_')}-{version}.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: {version}\n")
    lines = []
    for group, eps in entry_points.items():
        lines.append(f"[{group}]")
        lines += [f"{ep} = {target}" for ep, target in eps.items()]
        lines.append("")
    (info / "entry_points.txt").write_text("\n".join(lines))
    if monkeypatch is not None:
        monkeypatch.syspath_prepend(str(root))
    else:
        sys.path.insert(0, str(root))
    registry.clear_cache()
    return root
