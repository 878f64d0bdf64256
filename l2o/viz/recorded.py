"""Recorded episode states: written by ``l2o eval --record`` beside ``eval.json``, shown by
``l2o viz --replay``.

One ``.safetensors`` file holds, per results row, the plant states of all its episodes as
one tensor named ``"<method>/N=<num_samples>"``, (E, T + 1, S) float32 (the initial state
first). The results file names it under ``states_file`` (relative to the results file).
"""

from __future__ import annotations

from pathlib import Path

import torch

#: The file ``l2o eval --record`` writes, in the results directory.
STATES_FILE = "eval_states.safetensors"


def row_key(method: str, num_samples: int) -> str:
    return f"{method}/N={num_samples}"


def write_states(rows: list[dict], out_dir: str | Path) -> Path:
    """Move each row's ``states`` (E, T + 1, S) out of ``rows`` into one file in
    ``out_dir``; returns its path."""
    from safetensors.torch import save_file

    tensors = {
        row_key(r["method"], r["num_samples"]): r.pop("states").float().contiguous()
        for r in rows
        if "states" in r
    }
    path = Path(out_dir) / STATES_FILE
    path.parent.mkdir(parents=True, exist_ok=True)
    save_file(tensors, str(path))
    return path


def read_states(results_path: str | Path, results: dict) -> dict[str, torch.Tensor]:
    """The recorded states of a results file, key (:func:`row_key`) -> (E, T + 1, S); empty
    when it recorded none."""
    from safetensors.torch import load_file

    name = results.get("states_file")
    if not name:
        return {}
    return load_file(str(Path(results_path).parent / name))
