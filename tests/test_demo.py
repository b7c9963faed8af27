"""``knee-ocp demo`` runs on the embedded leg, and its results equal OpenSim's on the same files."""

import numpy as np

from knee_ocp.cli import main
from knee_ocp.io import read_sto
from tests import osim_reference as ref


def test_demo_writes_results_that_match_opensim(tmp_path, osim):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out)]) == 0
    for name in ("leg_inverse_dynamics.sto", "leg_MuscleAnalysis_Length.sto",
                 "leg_MuscleAnalysis_MomentArm_knee_angle.sto", "summary.txt"):
        assert (out / name).is_file(), name
    ours = read_sto(out / "leg_inverse_dynamics.sto")
    setup = tmp_path / "setup_id.xml"
    setup.write_text(f"""<?xml version="1.0" encoding="UTF-8" ?>
<OpenSimDocument Version="40000"><InverseDynamicsTool name="leg">
  <model_file>{out / 'leg.osim'}</model_file><coordinates_file>{out / 'swing.mot'}</coordinates_file>
  <lowpass_cutoff_frequency_for_coordinates>6</lowpass_cutoff_frequency_for_coordinates>
  <forces_to_exclude>Muscles</forces_to_exclude><output_gen_force_file>id.sto</output_gen_force_file>
</InverseDynamicsTool></OpenSimDocument>""")
    labels, t_ref, v_ref, _ = osim.run(ref.run_inverse_dynamics_tool, setup, tmp_path / "opensim")
    assert list(ours.labels) == labels
    assert np.abs(ours.data - v_ref).max() <= 1e-6 * np.abs(v_ref).max()
    # moment arms of the demo's muscles about the knee agree with OpenSim's at the motion's poses
    arms = read_sto(out / "leg_MuscleAnalysis_MomentArm_knee_angle.sto")
    knee = np.radians(read_sto(out / "swing.mot").column("knee_angle"))
    hip = np.radians(read_sto(out / "swing.mot").column("hip_flexion"))
    poses = np.column_stack([hip, knee])[::20]
    names, _, r_ref = osim.run(ref.muscle_geometry, out / "leg.osim", ["hip_flexion", "knee_angle"], poses,
                               ["knee_angle"])
    from knee_ocp.model import load_osim
    from knee_ocp.muscles.path import moment_arms

    model = load_osim(out / "leg.osim")
    data = model.create_data()
    ours_r = np.array([moment_arms(model, data, q, independent=True)[:, 1] for q in poses])
    assert np.abs(ours_r - r_ref[:, :, 0]).max() < 1e-7
    assert arms.n_columns == len(names)
