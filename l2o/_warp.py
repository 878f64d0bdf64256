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
