"""Trained learners shipped with l2o, as package data: ``l2o eval PRESET --pretrained``.

Each folder ``l2o/pretrained/<preset>/`` holds

* ``learned.yaml``: per-sample-count eval overrides in ``l2o tune``'s format (what a
  training run's ``learned.yaml`` holds), its checkpoints named relative to the folder;
* ``M<m>.safetensors``: each learner's network (:func:`l2o.checkpoint.save_safetensors`:
  tensors, and the checkpoint's header, spec and training history as JSON metadata);
* ``README.md``: the model card (task, sample counts, recipe, training command, data,
  seed, and the eval figures of the committed ``results/`` file).

``--pretrained`` points the preset's learned method (``eval.methods.l2o``) at that
``learned.yaml`` instead of a training run's. :func:`export_run` builds such a folder from
a run directory.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import torch
import yaml

from l2o.config import ConfigError, load_yaml

__all__ = [
    "METHOD",
    "PRETRAINED_DIR",
    "apply_pretrained",
    "available",
    "export_run",
    "fingerprint",
    "learned_file",
    "pretrained_dir",
]

#: Where the shipped learners live (inside the installed package).
PRETRAINED_DIR = Path(__file__).resolve().parent
#: Checkpoint entries only a resumed training needs; not shipped.
TRAINING_STATE = ("optimizer", "rng")
#: Dtypes :func:`export_run` may store a network's layer weights in.
LAYER_DTYPES = {"float32": torch.float32, "float16": torch.float16}
#: State-dict prefix of a learned update network's layers (the rest are its statistics).
LAYER_PREFIX = "mlp."
#: The eval method whose ``tuned`` file ``--pretrained`` replaces.
METHOD = "l2o"


def available() -> list[str]:
    """Names of the presets that ship a trained learner."""
    return sorted(p.parent.name for p in PRETRAINED_DIR.glob("*/learned.yaml"))


def pretrained_dir(name: str, key: str = "--pretrained") -> Path:
    """The folder of preset ``name``'s shipped learner; ConfigError naming the shipped ones."""
    folder = PRETRAINED_DIR / name
    if not (folder / "learned.yaml").is_file():
        have = ", ".join(available()) or "none"
        raise ConfigError(f"{key}: no shipped learner for {name!r}; shipped: {have}")
    return folder


def learned_file(name: str, key: str = "--pretrained") -> Path:
    """The ``learned.yaml`` of preset ``name``'s shipped learner."""
    return pretrained_dir(name, key) / "learned.yaml"


def apply_pretrained(eval_section: dict, name: str, key: str = "--pretrained") -> dict:
    """``eval_section`` (a config's ``eval`` dict) with :data:`METHOD`'s ``tuned`` file
    replaced by the shipped learner's ``learned.yaml``; ConfigError when the section has
    no such method."""
    methods = dict(eval_section.get("methods") or {})
    if METHOD not in methods:
        raise ConfigError(
            f"{key}: the config has no eval.methods.{METHOD} to load the shipped learner "
            f"into (has {', '.join(methods) or 'none'})"
        )
    methods[METHOD] = {**(methods[METHOD] or {}), "tuned": str(learned_file(name, key))}
    return {**eval_section, "methods": methods}


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def fingerprint(name: str) -> dict[str, Any]:
    """``{"name": name, "files": {file: sha256}}`` of the shipped learner, for eval.json."""
    folder = pretrained_dir(name)
    files = sorted([folder / "learned.yaml", *folder.glob("*.safetensors")])
    return {"name": name, "files": {p.name: _sha256(p) for p in files}}


def export_run(run_dir: str | Path, out_dir: str | Path, layers: str = "float32") -> Path:
    """Write a shipped-learner folder from a training run: every checkpoint that the
    run's ``learned.yaml`` names becomes ``M<m>.safetensors`` in ``out_dir`` (the same
    tensors, bit for bit), and ``out_dir/learned.yaml`` names those files.

    Args:
        run_dir: a finished training run (``learned.yaml`` and its checkpoints).
        out_dir: the folder to write (created; files of the same names are replaced).
        layers: dtype the network's layer weights are stored in: "float32" (bit for bit
            the run's) or "float16", which halves a learner's file; the layers are rounded
            once, and the shipped network is then that rounded one (loaded back as
            float32, so its inference is unchanged), which is why a shipped learner's
            figures must come from evaluating the shipped file. The input and output
            statistics stay float32.
    Returns: ``out_dir/learned.yaml``.
    """
    if layers not in LAYER_DTYPES:
        raise ConfigError(f"layers: {layers!r} is not valid; choose float32 or float16")
    from l2o.checkpoint import read, save_safetensors

    run_dir, out_dir = Path(run_dir), Path(out_dir)
    learned = load_yaml(run_dir / "learned.yaml")
    out_dir.mkdir(parents=True, exist_ok=True)
    for m, entry in learned.get("samples", {}).items():
        update = entry["config"].get("update", {})
        source = update.get("checkpoint")
        if source is None:
            continue
        path = Path(source) if Path(source).is_absolute() else run_dir / source
        target = out_dir / f"M{m}.safetensors"
        data = read(path, f"samples.{m}.config.update.checkpoint")
        # A resume file's optimiser and RNG states are of no use to a shipped network.
        data = {k: v for k, v in data.items() if k not in TRAINING_STATE}
        if layers != "float32":
            data["model"] = {
                k: v.to(LAYER_DTYPES[layers]) if k.startswith(LAYER_PREFIX) else v
                for k, v in data["model"].items()
            }
            data["stored_layers"] = layers
        save_safetensors(data, target)
        update["checkpoint"] = target.name
    with open(out_dir / "learned.yaml", "w") as fh:
        yaml.safe_dump(learned, fh, sort_keys=False)
    return out_dir / "learned.yaml"
