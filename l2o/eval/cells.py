"""Independent evaluation cells, run in this process, in worker processes or on Ray.

A *cell* is one unit of an evaluation grid (one rule at one sample count in ``l2o bench
rules``, one grid point at one sample count in ``l2o tune``): a picklable function of its
arguments that returns a JSON-able dict, written to the cell's own file. Cells share
nothing, and each seeds its episodes from the config it is given, so a cell's result does
not depend on where or in which order it ran: a run over W workers gives the serial run's
results (its wall-clock times aside).

Resuming is cell by cell: a cell whose file is finished is not handed to :func:`run_cells`
(the caller decides whether a stored file still matches the cell), and every result is
written as soon as its cell ends (atomically: a killed run leaves no half-written file), so
an interrupted run loses only the cells in flight.

Backends, chosen by :class:`CellBackend`:

* ``workers = 1`` and no Ray address: every cell in this process, in order;
* ``workers = W > 1``: a pool of W worker processes (each with the parent's torch
  thread count);
* ``ray_address``: one Ray task per cell on an existing cluster ("auto",
  "ray://host:10001"), one CPU each.
"""

from __future__ import annotations

import json
import logging
import multiprocessing
import os
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path

from l2o.config import ConfigError

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class Cell:
    """One unit of work: ``fn(*args)`` returns the dict written to ``path``."""

    path: Path
    """The cell's result file (JSON)."""
    fn: Callable[..., dict]
    """A module-level function (worker processes and Ray import it by name)."""
    args: tuple = ()
    """Its arguments (picklable)."""
    label: str = ""
    """How the cell is named in messages."""


def _default_start_method() -> str:
    return "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"


@dataclass(frozen=True)
class CellBackend:
    """Where cells run."""

    workers: int = 1
    """W: worker processes running cells at once (1: in this process)."""
    ray_address: str | None = None
    """Address of an existing Ray cluster to run the cells on (one task per cell)."""
    start_method: str = field(default_factory=_default_start_method)
    """How worker processes start: "fork" where the platform has it (no re-import of
    torch per worker; torch re-creates its thread pools in a forked child), else "spawn"."""

    def __post_init__(self):
        if self.workers < 1:
            raise ConfigError(f"--workers must be >= 1, got {self.workers}")

    @property
    def parallel(self) -> bool:
        return self.workers > 1 or self.ray_address is not None


def write_json(path: Path, data: dict) -> None:
    """Write ``data`` to ``path`` atomically (a temporary file, then a rename)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(data, indent=2))
    tmp.replace(path)


def _init_worker(threads: int) -> None:
    import torch

    torch.set_num_threads(threads)


def _call(fn: Callable[..., dict], args: tuple, threads: int) -> dict:
    _init_worker(threads)
    return fn(*args)


def run_cells(
    cells: Sequence[Cell],
    backend: CellBackend | None = None,
    on_result: Callable[[Cell, dict], None] | None = None,
) -> list[dict]:
    """Run ``cells``, write each result to its file as it ends, and return the results in
    the order of ``cells`` (whatever order they finished in).

    ``on_result(cell, result)`` is called in this process after each cell's file is
    written. The first failing cell's exception is raised once the cells in flight have
    ended (their results are kept on disk; cells not yet started are not run).
    """
    backend = backend or CellBackend()
    results: list[dict | None] = [None] * len(cells)

    def done(i: int, result: dict) -> None:
        write_json(cells[i].path, result)
        results[i] = result
        if on_result is not None:
            on_result(cells[i], result)

    if not cells:
        return []
    if backend.ray_address is not None:
        _run_ray(cells, backend, done)
    elif backend.workers > 1 and len(cells) > 1:
        _run_pool(cells, backend, done)
    else:
        for i, cell in enumerate(cells):
            done(i, cell.fn(*cell.args))
    return results  # type: ignore[return-value]


def _threads() -> int:
    import torch

    return torch.get_num_threads()


def _run_pool(cells: Sequence[Cell], backend: CellBackend, done) -> None:
    context = multiprocessing.get_context(backend.start_method)
    workers = min(backend.workers, len(cells))
    threads = _threads()
    with ProcessPoolExecutor(workers, mp_context=context) as pool:
        pending = {pool.submit(_call, c.fn, c.args, threads): i for i, c in enumerate(cells)}
        error: BaseException | None = None
        while pending:
            finished, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in finished:
                i = pending.pop(future)
                if future.cancelled():
                    continue
                exc = future.exception()
                if exc is not None:
                    if error is None:
                        error = exc
                        logger.error("cell %s failed: %s", cells[i].label or i, exc)
                        for other in pending:
                            other.cancel()
                    continue
                done(i, future.result())
        if error is not None:
            raise error


def _run_ray(cells: Sequence[Cell], backend: CellBackend, done) -> None:
    try:
        import ray
    except ModuleNotFoundError:
        raise ConfigError("--ray-address: Ray is not installed (pip install ray)") from None
    if not ray.is_initialized():
        ray.init(
            address=backend.ray_address,
            include_dashboard=False,
            log_to_driver=False,
            configure_logging=False,
        )
    remote = ray.remote(num_cpus=1)(_call)
    threads = _threads()
    futures = {remote.remote(c.fn, c.args, threads): i for i, c in enumerate(cells)}
    while futures:
        ready, _ = ray.wait(list(futures), num_returns=1)
        for ref in ready:
            i = futures.pop(ref)
            try:
                result = ray.get(ref)
            except Exception:
                for other in futures:
                    ray.cancel(other)
                raise
            done(i, result)
