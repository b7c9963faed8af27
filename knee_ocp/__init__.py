"""knee_ocp: muscle, ligament and knee contact forces during gait.

OpenSim models loaded exactly into Pinocchio, muscle paths and moment arms from frame Jacobians,
inverse dynamics with external loads, and (in later modules) ProxSuite and CasADi solvers.
"""

from knee_ocp.errors import InputError, UnsupportedError

__version__ = "0.1.0.dev0"

__all__ = ["InputError", "UnsupportedError", "__version__"]
