"""Shared fixtures. Every test runs on the CPU device."""

from pathlib import Path

import pytest
import warp as wp

from warp_fvm import quiet as quiet_warp

ROOT = Path(__file__).resolve().parents[1]
SCENES = ROOT / "scenes"

quiet_warp()


@pytest.fixture(scope="session")
def cpu():
    wp.init()
    return wp.get_device("cpu")


def beam(**over):
    """A small cantilever scene as a dict (edit and pass to ``parse_scene``)."""
    scene = {
        "name": "beam",
        "precision": "float64",
        "mesh": {"shape": "rectangle", "length": 3.0, "height": 1.5, "origin": [0.0, -0.75],
                 "cells": [6, 2], "diagonal": "right"},
        "material": {"young": 1.0e5, "poisson": 0.3, "density": 100.0},
        "time": {"dt": 1.0e-3, "duration": 0.05, "output_every": 10},
        "fixed": [{"side": "left"}],
    }
    for key, value in over.items():
        section, _, name = key.partition("__")
        if name:
            scene.setdefault(section, {})[name] = value
        elif value is None:
            scene.pop(section, None)
        else:
            scene[section] = value
    return scene


def one_error_line(capfd) -> str:
    """The one line on stderr (asserting that there is exactly one and no traceback)."""
    captured = capfd.readouterr()
    lines = [ln for ln in captured.err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in captured.err, captured.err
    return lines[0]
