"""Every example runs, and what it prints follows from the model (not from stored output)."""

import importlib.util
from pathlib import Path

import numpy as np

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _load(name):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_moment_arms_example(tmp_path, capsys):
    ex = _load("01_moment_arms")
    model, knee = ex.prepare_problem(tmp_path)
    assert model.n_muscles == 3 and len(knee) == 12
    ex.main()
    rows = [line for line in capsys.readouterr().out.splitlines()[1:] if line.strip()]
    assert len(rows) == len(knee)
    values = np.array([[float(x) for x in r.split("|")[1:]] for r in rows])
    # the vasti extend the knee (positive about knee_angle in OpenSim's sign), biceps short head flexes
    assert np.all(values[:, 0] > 0) and np.all(values[:, 1] < 0)
