"""The entry-point registry against fake distributions installed on a temporary path."""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import pytest

from l2o import registry


def write_distribution(root: Path, name: str, version: str, entry_points: dict[str, dict]) -> None:
    """A minimal installed distribution: ``<name>-<version>.dist-info`` with METADATA and
    entry_points.txt, as pip would leave it in site-packages."""
    info = root / f"{name.replace('-', '_')}-{version}.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: {version}\n")
    lines = []
    for group, eps in entry_points.items():
        lines.append(f"[{group}]")
        lines += [f"{ep} = {target}" for ep, target in eps.items()]
        lines.append("")
    (info / "entry_points.txt").write_text("\n".join(lines))


@pytest.fixture
def fake_plugins(tmp_path, monkeypatch, fresh_registry):
    """Two fake distributions (on two sys.path entries) plus their modules.

    * ``alpha-plugins``: ``fake_ok`` (imports), ``fake_missing`` (module does not exist),
      ``fake_raises`` (module raises at import), ``fake_dup`` (also claimed by zeta).
    * ``zeta-plugins``: ``fake_dup`` and ``fake_zeta``.
    """
    alpha, zeta = tmp_path / "alpha_site", tmp_path / "zeta_site"
    alpha.mkdir()
    zeta.mkdir()
    (alpha / "l2o_fake_alpha.py").write_text(
        "class Good:\n    origin = 'alpha'\n\nclass Dup:\n    origin = 'alpha'\n"
    )
    (alpha / "l2o_fake_raises.py").write_text("raise RuntimeError('plugin exploded')\n")
    (zeta / "l2o_fake_zeta.py").write_text(
        "class Dup:\n    origin = 'zeta'\n\nclass Other:\n    origin = 'zeta'\n"
    )
    write_distribution(
        alpha,
        "alpha-plugins",
        "1.0",
        {
            "l2o.samplers": {
                "fake_ok": "l2o_fake_alpha:Good",
                "fake_missing": "l2o_fake_nowhere:Thing",
                "fake_raises": "l2o_fake_raises:Thing",
                "fake_dup": "l2o_fake_alpha:Dup",
            }
        },
    )
    write_distribution(
        zeta,
        "zeta-plugins",
        "2.0",
        {"l2o.samplers": {"fake_dup": "l2o_fake_zeta:Dup", "fake_zeta": "l2o_fake_zeta:Other"}},
    )
    modules = ("l2o_fake_alpha", "l2o_fake_raises", "l2o_fake_zeta", "l2o_fake_nowhere")

    def install(order=("alpha", "zeta")):
        for which in reversed(order):  # the first named ends up first on sys.path
            monkeypatch.syspath_prepend(str(alpha if which == "alpha" else zeta))
        registry.clear_cache()

    yield install
    for mod in modules:  # later tests must not find the fakes imported
        sys.modules.pop(mod, None)


def test_builtins_are_registered_like_plugins():
    names = registry.available("samplers")
    assert {"gaussian", "halton", "sobol", "bspline"} <= set(names)
    assert names == sorted(names)
    assert {"mppi", "cem"} <= set(registry.available("updates"))
    info = {p.name: p for p in registry.plugins("updates")}
    assert info["mppi"].distribution == "l2o-mpc"
    assert info["mppi"].value == "l2o.updates.mppi:MPPIUpdate"
    assert registry.load("updates", "mppi").__name__ == "MPPIUpdate"
    # Cached: the same object comes back.
    assert registry.load("updates", "mppi") is registry.load("updates", "mppi")


def test_fake_plugins_are_listed_with_their_distribution(fake_plugins):
    fake_plugins()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the duplicate's warning has its own test
        infos = {p.name: p for p in registry.plugins("samplers")}
    assert infos["fake_ok"].distribution == "alpha-plugins"
    assert infos["fake_ok"].version == "1.0"
    assert infos["fake_zeta"].distribution == "zeta-plugins"
    assert registry.load("samplers", "fake_ok").origin == "alpha"
    # Listing imports nothing.
    assert "l2o_fake_raises" not in sys.modules


@pytest.mark.parametrize("target", ["fake_missing", "fake_raises"])
def test_broken_plugin_is_reported_by_name(fake_plugins, target):
    fake_plugins()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        registry.available("samplers")
    with pytest.raises(registry.PluginLoadError) as exc:
        registry.load("samplers", target)
    message = str(exc.value)
    assert repr(target) in message
    assert "alpha-plugins" in message
    expected = "ModuleNotFoundError" if target == "fake_missing" else "plugin exploded"
    assert expected in message
    # The others still load, built-ins included.
    assert registry.load("samplers", "fake_ok").origin == "alpha"
    assert registry.load("samplers", "halton").__name__ == "HaltonSampler"


def test_load_all_warns_about_broken_plugins_and_loads_the_rest(fake_plugins):
    fake_plugins()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        loaded = registry.load_all("samplers")
    messages = [str(w.message) for w in caught]
    assert any("'fake_missing'" in m and "failed to load" in m for m in messages)
    assert any("'fake_raises'" in m and "plugin exploded" in m for m in messages)
    assert "fake_missing" not in loaded and "fake_raises" not in loaded
    assert loaded["fake_ok"].origin == "alpha"
    assert loaded["fake_zeta"].origin == "zeta"
    assert loaded["halton"].__name__ == "HaltonSampler"


@pytest.mark.parametrize("order", [("alpha", "zeta"), ("zeta", "alpha")])
def test_duplicate_name_warns_and_picks_deterministically(fake_plugins, order):
    fake_plugins(order)
    with pytest.warns(UserWarning, match="fake_dup") as caught:
        names = registry.available("samplers")
    message = next(str(w.message) for w in caught if "fake_dup" in str(w.message))
    assert "alpha-plugins" in message and "zeta-plugins" in message
    assert names.count("fake_dup") == 1
    # Whatever the path order, the alphabetically first distribution wins.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert registry.load("samplers", "fake_dup").origin == "alpha"
        info = {p.name: p for p in registry.plugins("samplers")}["fake_dup"]
    assert info.distribution == "alpha-plugins"


def test_same_distribution_twice_is_not_a_duplicate(fake_plugins, tmp_path, monkeypatch):
    fake_plugins(("alpha",))
    # The zeta distribution on a second path entry (e.g. an editable install seen twice).
    copy = tmp_path / "zeta_copy"
    write_distribution(
        copy, "zeta-plugins", "2.0", {"l2o.samplers": {"fake_zeta": "l2o_fake_zeta:Other"}}
    )
    monkeypatch.syspath_prepend(str(copy))
    monkeypatch.syspath_prepend(str(tmp_path / "zeta_site"))
    registry.clear_cache()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert "fake_zeta" in registry.available("samplers")
    assert not [w for w in caught if "'fake_zeta'" in str(w.message)]


def test_unknown_name_lists_installed_names(fake_plugins):
    fake_plugins()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(registry.UnknownPluginError) as exc:
            registry.load("samplers", "no_such_sampler")
    message = str(exc.value)
    assert "'no_such_sampler'" in message
    for name in ("halton", "gaussian", "sobol", "bspline", "fake_ok", "fake_zeta"):
        assert name in message
    assert isinstance(exc.value, KeyError)
    assert "halton" in exc.value.installed


def test_unknown_kind_lists_the_kinds(fresh_registry):
    with pytest.raises(registry.UnknownPluginError) as exc:
        registry.available("samplerz")
    for kind in registry.GROUPS:
        assert kind in str(exc.value)


def test_clear_cache_forgets_removed_plugins(fake_plugins, monkeypatch):
    fake_plugins(("zeta",))
    assert "fake_zeta" in registry.available("samplers")
    monkeypatch.undo()  # the fake site dirs leave sys.path
    registry.clear_cache()
    assert "fake_zeta" not in registry.available("samplers")
