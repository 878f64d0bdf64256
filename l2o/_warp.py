"""Warp start-up shared by every kernel module: initialise once, quietly."""

from __future__ import annotations

import functools
import os


@functools.cache
def init_warp():
    """Import and initialise Warp once; return the module.

    Warp's greeting and its "no CUDA driver" warning are routine on CPU machines, so they
    are hidden unless ``L2O_WARP_VERBOSE=1``. Real errors still surface.
    """
    import warp as wp

    if os.environ.get("L2O_WARP_VERBOSE", "") not in ("1", "true"):
        wp.config.quiet = True
        # Log levels arrived in later Warp releases than the floor pyproject allows.
        if hasattr(wp, "LOG_ERROR"):
            wp.config.log_level = wp.LOG_ERROR
    wp.init()
    return wp


def repoint(cmd, ptrs: list[int], positions, tensors) -> None:
    """Point a recorded launch (``wp.launch(..., record_cmd=True)``) at ``tensors``: the
    argument at each of ``positions`` is replaced only where its tensor's address differs
    from the one in ``ptrs`` (updated), since building a descriptor costs more than the
    comparison."""
    import warp as wp

    for i, (position, t) in enumerate(zip(positions, tensors, strict=True)):
        if ptrs[i] != t.data_ptr():
            cmd.set_param_at_index_from_ctype(position, wp.from_torch(t, return_ctype=True))
            ptrs[i] = t.data_ptr()
