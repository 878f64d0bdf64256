"""Where an eval ran: the software and machine that ``eval.json`` records beside its figures.

:func:`provenance` returns one JSON-ready dict::

    {"l2o": "0.1.0", "git_commit": "3f2c...", "git_dirty": False,
     "python": "3.12.3", "packages": {"torch": "2.7.1+cpu", "warp-lang": "1.8.0",
     "tensordict": "0.10.0", "torchrl": "0.10.0", ...},
     "device": "cpu", "gpu": None, "cpu": "AMD EPYC 7B13", "threads": 1,
     "cores": 2, "platform": "Linux-6.8...-x86_64", "date": "2026-12-16T15:50:04Z",
     "numerics": "AuthenticAMD AVX512 torch 2.13.0+cpu"}

``git_commit`` is the commit of the checkout l2o was imported from (None for an installed
wheel or without git); ``git_dirty`` whether that checkout had uncommitted changes to
tracked files (a figure from a dirty tree is not reproducible from the commit alone).
The per-row ``config`` entries of ``eval.json`` hold the resolved config each row ran with;
this dict holds what those configs do not: the code and the machine.

``numerics`` (:func:`numerics_key`) names what decides a CPU run's last bits beyond the
code: torch's build and the kernels it and its BLAS pick for the CPU. MKL, torch's BLAS,
picks its matrix-product kernels by CPU vendor as well as instruction set (on an AMD EPYC
it runs the same kernels whatever ``MKL_CBWR`` asks for, and they round differently from
those it runs on an Intel Xeon), and a closed loop amplifies a last-bit difference into a
different episode. Runs with the same key reproduce bit for bit; runs with different keys
agree to float rounding step by step and statistically over episodes.
"""

from __future__ import annotations

import os
import platform
import subprocess
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path
from typing import Any

__all__ = [
    "PACKAGES",
    "cpu_model",
    "cpu_vendor",
    "git_commit",
    "numerics_key",
    "package_versions",
    "provenance",
]

#: Distributions whose versions change results: the tensor, environment and kernel stacks.
PACKAGES = ("torch", "warp-lang", "tensordict", "torchrl", "numpy", "scipy", "mujoco")

_ROOT = Path(__file__).resolve().parents[2]


def package_versions(names: tuple[str, ...] = PACKAGES) -> dict[str, str | None]:
    """``{distribution: installed version}`` (None where it is not installed)."""
    out: dict[str, str | None] = {}
    for name in names:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def git_commit(root: str | Path = _ROOT) -> tuple[str | None, bool | None]:
    """``(commit, dirty)`` of the git checkout at ``root``; ``(None, None)`` outside one."""
    if not (Path(root) / ".git").exists():
        return None, None
    try:
        sha = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
        status = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout
    except (OSError, subprocess.SubprocessError):
        return None, None
    return sha or None, bool(status.strip())


def _cpuinfo(field: str) -> str | None:
    """The first value of ``field`` in ``/proc/cpuinfo`` (Linux), else None."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith(field):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return None


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo`` on Linux), else what :mod:`platform` knows."""
    return _cpuinfo("model name") or platform.processor() or platform.machine()


def cpu_vendor() -> str:
    """The CPU's vendor id (``GenuineIntel``, ``AuthenticAMD``; ``/proc/cpuinfo``), else
    the architecture."""
    return _cpuinfo("vendor_id") or platform.machine()


def numerics_key() -> str:
    """What a CPU run's floats depend on beyond the code (module docstring), e.g.
    ``"GenuineIntel AVX512 torch 2.13.0+cpu"``: the CPU vendor, the instruction set torch's
    kernels use (``torch.backends.cpu.get_cpu_capability()``) and torch's version."""
    import torch

    return f"{cpu_vendor()} {torch.backends.cpu.get_cpu_capability()} torch {torch.__version__}"


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def provenance(device: str = "cpu") -> dict[str, Any]:
    """The software and machine of this process, for ``eval.json`` (module docstring).

    Args:
        device: the torch device the eval ran on ("cpu", "cuda", "cuda:1"); the GPU's
            name is recorded when it is a CUDA device.
    """
    import torch

    from l2o import __version__

    commit, dirty = git_commit()
    gpu = None
    if str(device).startswith("cuda") and torch.cuda.is_available():
        gpu = torch.cuda.get_device_name(torch.device(device))
    return {
        "l2o": __version__,
        "git_commit": commit,
        "git_dirty": dirty,
        "python": platform.python_version(),
        "packages": package_versions(),
        "device": str(device),
        "gpu": gpu,
        "cpu": cpu_model(),
        "threads": torch.get_num_threads(),
        "cores": _cores(),
        "platform": platform.platform(),
        "date": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "numerics": numerics_key(),
    }
