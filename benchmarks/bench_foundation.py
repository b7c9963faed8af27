"""Speed of the foundation against OpenSim, measured in the same run.

    python benchmarks/bench_foundation.py [--shared ../shared/data]

1. Moment arms of every muscle about every coordinate at one pose (gait2392, 92 x 23): knee_ocp
   ``moment_arms`` vs OpenSim ``Muscle.computeMomentArm`` for each pair.
2. Inverse dynamics over the subject01 walk: knee_ocp ``run_inverse_dynamics_setup`` vs OpenSim's
   ``InverseDynamicsTool.run`` (both include reading the inputs and writing the output).

Prints medians with min-max over repeats, and the ratio OpenSim / knee_ocp.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import platform
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def _stats(samples):
    s = np.asarray(samples)
    return float(np.median(s)), float(s.min()), float(s.max())


def osim_moment_arms(model_path, qc, names, repeats):
    from tests.osim_reference import _load, _opensim, _set_coordinates

    osim = _opensim()
    model = _load(osim, model_path)
    state = model.initSystem()
    _set_coordinates(osim, model, state, names, qc)
    muscles, cs = model.getMuscles(), model.getCoordinateSet()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        for i in range(muscles.getSize()):
            m = muscles.get(i)
            for j in range(cs.getSize()):
                m.computeMomentArm(state, cs.get(j))
        times.append(time.perf_counter() - t)
    return times


def osim_id(setup, repeats):
    from tests.osim_reference import run_inverse_dynamics_tool

    times = []
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as d:
            t = time.perf_counter()
            run_inverse_dynamics_tool(setup, d)
            times.append(time.perf_counter() - t)
    return times


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--shared", default=str(REPO.parent / "shared" / "data"))
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    shared = Path(args.shared)
    from knee_ocp.model import load_osim
    from knee_ocp.muscles.path import moment_arms
    from knee_ocp.solvers.id_tool import run_inverse_dynamics_setup
    from tests.models import MODELS, random_poses
    from tests.test_inverse_dynamics import _subject01_setup

    print(f"python {platform.python_version()}, {platform.processor() or platform.machine()}, "
          f"{mp.cpu_count()} cores")
    path = shared / MODELS["gait2392"]
    model = load_osim(path)
    data = model.create_data()
    qc = random_poses(model, 1, seed=0)[0]
    for _ in range(10):
        moment_arms(model, data, qc)
    ours = []
    for _ in range(args.repeats):
        t = time.perf_counter()
        for _ in range(20):
            moment_arms(model, data, qc)
        ours.append((time.perf_counter() - t) / 20)
    with ProcessPoolExecutor(1, mp_context=mp.get_context("spawn")) as ex:
        theirs = ex.submit(osim_moment_arms, path, qc, list(model.coordinate_names), args.repeats).result()
        tmp = Path(tempfile.mkdtemp())
        setup = _subject01_setup(shared, tmp)
        their_id = ex.submit(osim_id, setup, args.repeats).result()
    o, t = _stats(ours), _stats(theirs)
    print(f"moment arms, 92 muscles x 23 coordinates, one pose: knee_ocp {o[0] * 1e3:.3f} ms "
          f"({o[1] * 1e3:.3f}-{o[2] * 1e3:.3f}), OpenSim {t[0] * 1e3:.1f} ms ({t[1] * 1e3:.1f}-{t[2] * 1e3:.1f}); "
          f"ratio {t[0] / o[0]:.0f}x")
    our_id = []
    for _ in range(args.repeats):
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            run_inverse_dynamics_setup(setup, d)
            our_id.append(time.perf_counter() - t0)
    o, t = _stats(our_id), _stats(their_id)
    print(f"inverse dynamics, subject01 walk: knee_ocp {o[0]:.3f} s ({o[1]:.3f}-{o[2]:.3f}), OpenSim "
          f"{t[0]:.3f} s ({t[1]:.3f}-{t[2]:.3f}); ratio {t[0] / o[0]:.1f}x")


if __name__ == "__main__":
    main()
