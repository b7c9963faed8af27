"""Reference computations with OpenSim itself, run in a spawned process (see conftest.osim).

Each function takes plain Python / NumPy arguments and returns plain NumPy results, so that it can be
pickled across the process boundary. Nothing here imports knee_ocp.
"""

from __future__ import annotations

import numpy as np


def _opensim():
    import opensim

    opensim.Logger.setLevelString("error")
    try:
        opensim.Logger.removeFileSink()
    except Exception:  # pragma: no cover - older builds
        pass
    return opensim


def version() -> str:
    return _opensim().GetVersion()


def opensim_module():
    """The opensim module, logging quiet and no ``opensim.log`` file. Use in reference functions."""
    return _opensim()
