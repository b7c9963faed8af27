"""The OpenSim models the toolkit must import, by short name, relative to ../shared/data."""

MODELS = {
    "gait2392": "opensim-models/Models/Gait2392_Simbody/gait2392_thelen2003muscle.osim",
    "gait2392_millard": "opensim-models/Models/Gait2392_Simbody/gait2392_millard2012muscle.osim",
    "gait2354": "opensim-models/Models/Gait2354_Simbody/gait2354_simbody.osim",
    "subject01": "opensim-models/Pipelines/Gait2392_Simbody/OutputReference/subject01_simbody.osim",
    "rajagopal2016": "opensim-models/Models/Rajagopal/Rajagopal2016.osim",
    "rajagopal2023": "opensim-models/Models/Rajagopal/RajagopalLaiUhlrich2023.osim",
    "gc5": "gc5-ps/2_make_knee_weaker/GC5.osim",
    "jam_dm": "jam/gc6-dm/DM.osim",
    "jam_lenhart2015": "jam/opensim-jam/models/lenhart2015/lenhart2015.osim",
    "jam_cams": "jam/opensim-jam/models/cams/cams_Mplus_right_contact.osim",
}


def random_poses(model, n, seed=0):
    """``n`` coordinate vectors (n, n_coordinates): independent coordinates uniform in their ranges,
    couplers applied, locked coordinates at their defaults. Ranges wider than +-3 (rad or m) are clipped to it."""
    import numpy as np

    rng = np.random.default_rng(seed)
    lo = np.array([model.coordinates[i].range[0] for i in model.independent])
    hi = np.array([model.coordinates[i].range[1] for i in model.independent])
    lo, hi = np.clip(lo, -3.0, 3.0), np.clip(hi, -3.0, 3.0)
    qi = rng.uniform(lo, hi, size=(n, model.n_independent))
    for k, i in enumerate(model.independent):  # OpenSim keeps a locked coordinate at its default
        if model.coordinates[i].locked:
            qi[:, k] = model.coordinates[i].default_value
    return np.array([model.couple(x) for x in qi])


def write_default_cmc_inputs(out):
    """The default hinge model and the inputs CMC runs it on, written to ``out``: the normative gait
    trial's files and the demo's reserve actuators (``paths["reserves"]``)."""
    from knee_ocp.default_model import build_default_model
    from knee_ocp.default_model.trial import write_normative_trial
    from knee_ocp.demo.gait import write_demo_force_set

    hinge = build_default_model()
    _, paths = write_normative_trial(hinge, out)
    paths["reserves"] = write_demo_force_set(hinge, out / "reserves.xml")
    return hinge, paths
