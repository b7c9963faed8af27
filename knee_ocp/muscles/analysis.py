"""OpenSim MuscleAnalysis-style outputs: muscle-tendon lengths and moment arms over a motion."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from knee_ocp.io import write_sto
from knee_ocp.muscles.path import moment_arms
from knee_ocp.solvers.motion import motion_states

__all__ = ["MuscleAnalysisResult", "muscle_analysis"]


@dataclass(frozen=True)
class MuscleAnalysisResult:
    """``length`` (n_frames, n_muscles) m and ``moment_arm`` (n_frames, n_muscles, n_coordinates) m."""

    time: np.ndarray
    muscle_names: tuple[str, ...]
    coordinate_names: tuple[str, ...]
    length: np.ndarray
    moment_arm: np.ndarray
    files: tuple[Path, ...] = ()


def muscle_analysis(model, coordinates, out_dir=None, name=None, lowpass_hz=None,
                    time_range=(-np.inf, np.inf), progress=False) -> MuscleAnalysisResult:
    """Lengths and moment arms of every muscle about every independent coordinate over a motion.

    Writes ``<name>_MuscleAnalysis_Length.sto`` and one ``<name>_MuscleAnalysis_MomentArm_<coordinate>.sto``
    per independent coordinate into ``out_dir`` when given (atomically, as OpenSim names them).
    """
    states = motion_states(model, coordinates, lowpass_hz, time_range, tool="analyze")
    data = model.create_data()
    n = len(states.time)
    length = np.zeros((n, model.n_muscles))
    arms = np.zeros((n, model.n_muscles, model.n_independent))
    frames = range(n)
    if progress and n > 50:
        from tqdm import tqdm

        frames = tqdm(frames, desc="muscle analysis", unit="frame")
    for k in frames:
        arms[k] = moment_arms(model, data, states.qc[k], independent=True)
        length[k] = data.muscle_length
    files = []
    if out_dir is not None:
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        name = name or model.name
        files.append(write_sto(out_dir / f"{name}_MuscleAnalysis_Length.sto", time=states.time,
                               labels=model.muscle_names, data=length, in_degrees=False, name="Length"))
        for j, c in enumerate(model.independent_names):
            files.append(write_sto(out_dir / f"{name}_MuscleAnalysis_MomentArm_{c}.sto", time=states.time,
                                   labels=model.muscle_names, data=arms[:, :, j], in_degrees=False,
                                   name=f"MomentArm_{c}"))
    return MuscleAnalysisResult(states.time, model.muscle_names, model.independent_names, length, arms,
                                tuple(files))
