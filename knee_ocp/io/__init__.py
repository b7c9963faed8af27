"""Reading OpenSim files: storage tables, markers, external loads, tool setups; OpenSim's filtering.

Nothing here imports opensim or casadi.
"""

from knee_ocp.io.external_loads import (
    ExternalForceSpec,
    ExternalForceValues,
    ExternalLoads,
    read_external_loads,
)
from knee_ocp.io.filtering import NaturalSpline, SmoothedCoordinates, smooth_coordinates
from knee_ocp.io.setup import (
    AnalysisSpec,
    AnalyzeSetup,
    InverseDynamicsSetup,
    read_analyze_setup,
    read_inverse_dynamics_setup,
    read_setup,
)
from knee_ocp.io.storage import Table, read_mot, read_sto, write_sto
from knee_ocp.io.trc import MarkerTable, read_trc, write_trc

__all__ = [
    "AnalysisSpec",
    "AnalyzeSetup",
    "ExternalForceSpec",
    "ExternalForceValues",
    "ExternalLoads",
    "InverseDynamicsSetup",
    "MarkerTable",
    "NaturalSpline",
    "SmoothedCoordinates",
    "Table",
    "read_analyze_setup",
    "read_external_loads",
    "read_inverse_dynamics_setup",
    "read_mot",
    "read_setup",
    "read_sto",
    "read_trc",
    "smooth_coordinates",
    "write_sto",
    "write_trc",
]
