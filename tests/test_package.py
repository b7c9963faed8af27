"""The package imports without casadi and the reference process runs OpenSim."""

import subprocess
import sys

from tests import osim_reference


def test_import_does_not_load_casadi():
    # opensim bundles its own CasADi; knee_ocp must import casadi only where a solver needs it.
    code = "import sys, knee_ocp, knee_ocp.io, knee_ocp.model; print('casadi' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_opensim_reference_process(osim):
    assert osim.run(osim_reference.version).startswith("4.6")
