"""Surrogates of the elastic-foundation contact model: sampling designs, a resumable sample store
evaluated in parallel (local processes or Dask), Kriging and MLP fits usable in NumPy and CasADi."""

from knee_ocp.contact.surrogate.adaptive import AdaptiveResult, AdaptiveSurrogate
from knee_ocp.contact.surrogate.features import INPUT_SPACES, InputFeatures, PoseChain
from knee_ocp.contact.surrogate.base import Surrogate, SurrogateRangeWarning, load_surrogate
from knee_ocp.contact.surrogate.kriging import KrigingSurrogate, UninformativeKrigingWarning, fit_kriging
from knee_ocp.contact.surrogate.local_kriging import LocalKrigingSurrogate, fit_local_kriging
from knee_ocp.contact.surrogate.mlp import MLPSurrogate, fit_mlp
from knee_ocp.contact.surrogate.parallel import SampleRun, sample
from knee_ocp.contact.surrogate.problem import (CENTRE_NAMES, N_LOADS, OUTPUT_NAMES, ContactProblem, JointPoseMap,
                                                evaluate_poses)
from knee_ocp.contact.surrogate.sampling import (DEFAULT_SPREAD, Design, combine, gait_trajectory,
                                                 implant_gait_trajectory, latin_hypercube, motion_design,
                                                 passive_flexion, seat_trajectory)
from knee_ocp.contact.surrogate.store import SampleStore, Samples

__all__ = ["ContactProblem", "JointPoseMap", "OUTPUT_NAMES", "N_LOADS", "CENTRE_NAMES", "evaluate_poses",
           "Design", "latin_hypercube", "motion_design", "combine", "gait_trajectory", "implant_gait_trajectory",
           "passive_flexion",
           "seat_trajectory", "DEFAULT_SPREAD", "SampleStore", "Samples", "sample", "SampleRun",
           "Surrogate", "SurrogateRangeWarning", "load_surrogate", "KrigingSurrogate", "UninformativeKrigingWarning", "fit_kriging",
           "LocalKrigingSurrogate", "fit_local_kriging",
           "MLPSurrogate", "fit_mlp", "AdaptiveSurrogate", "AdaptiveResult", "InputFeatures", "PoseChain",
           "INPUT_SPACES"]
