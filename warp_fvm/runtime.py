"""Warp's runtime settings for a library user: ``warp_fvm.quiet()``."""

from __future__ import annotations


def quiet() -> None:
    """Keep Warp's banner and module-load lines off the console (warnings still show)."""
    import warp as wp

    if hasattr(wp, "LOG_WARNING"):
        wp.config.log_level = wp.LOG_WARNING
    else:  # Warp before 1.19
        wp.config.quiet = True
