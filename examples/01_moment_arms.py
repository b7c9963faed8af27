"""Import an OpenSim model and compute every muscle's moment arm about every coordinate.

Uses the embedded demo leg (written as an ordinary .osim file), so it runs anywhere:

    python examples/01_moment_arms.py
"""

from pathlib import Path
import tempfile

import numpy as np

from knee_ocp.demo.leg import write_leg_model
from knee_ocp.model import load_osim
from knee_ocp.muscles.path import moment_arms


def prepare_problem(folder=None):
    """The model and a knee flexion sweep over walking's range (rad)."""
    folder = Path(folder or tempfile.mkdtemp())
    model = load_osim(write_leg_model(folder / "leg.osim"))
    knee = np.radians(np.linspace(-60, 0, 12))  # the range of walking; the demo leg has no patella
    return model, knee


def main():
    model, knee = prepare_problem()
    data = model.create_data()
    k = model.coordinate_index("knee_angle")
    print("knee flexion (deg) | " + " | ".join(f"{m} (mm)" for m in model.muscle_names))
    for angle in knee:
        qc = model.default_coordinates()
        qc[k] = angle
        r = moment_arms(model, data, qc)[:, k]
        print(f"{np.degrees(angle):8.1f} | " + " | ".join(f"{1e3 * x:7.1f}" for x in r))


if __name__ == "__main__":
    main()
