"""CMC6: computed muscle control on the default model's 6-DOF knees in quasi-static equilibrium.

The default model with its 6-DOF knees (both sides: ligaments, implant elastic-foundation contact,
free patellae) walks the normative trial of the demo (written for the hinge model, whose file lacks
the secondary coordinates: they are not tracked). A short run in mid stance of the right leg
(0.40-0.47 s, 37-43 % of the cycle: three windows after CMC's 0.03 s initialisation).

References, independent of the CMC6 code path:

- the elastic foundation's plain twin (:func:`~knee_ocp.contact.compute_contact_reference`: trimesh ray
  casting, explicit sums) at the reported pose, meshes placed from the model's body placements;
- Newton's laws on the patella at the reported pose: quadriceps tensions along their last path
  segments, the patellar tendon and retinacula from Blankevoort's law written out here, the
  patellofemoral contact from the twin, the patella's weight; its force and moment balance;
- the hinge variant of the same model: its joint reaction (the 1-DOF tibiofemoral contact force) on
  CMC6's own tracked kinematics and actuator forces.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from knee_ocp.errors import InputError

T0, T1 = 0.40, 0.47


@pytest.fixture(scope="module")
def trial(tmp_path_factory):
    from tests.models import write_default_cmc_inputs

    out = tmp_path_factory.mktemp("cmc6")
    hinge, paths = write_default_cmc_inputs(out)
    return hinge, paths, out


@pytest.fixture(scope="module")
def knees():
    from knee_ocp.default_model import build_default_model
    from knee_ocp.default_model.knee6dof import default_knee_model

    model = build_default_model(knee="6dof")
    return model, [default_knee_model(model, side) for side in ("r", "l")]


@pytest.fixture(scope="module")
def run(trial, knees):
    from knee_ocp.solvers.cmc_tool import run_cmc, tracking_tasks

    _, paths, out = trial
    model, kn = knees
    res = run_cmc(model, paths["coordinates"], tracking_tasks(model, 100.0, kn), None, [paths["reserves"]],
                  external_loads=paths["external_loads"], time_range=(T0, T1), lowpass_hz=6.0, knees=kn,
                  out_dir=out / "cmc6", name="walk")
    return res, out / "cmc6"


def test_windows_feasible_and_every_knee_in_equilibrium(run):
    """Every window's QP meets its task accelerations; every knee's equilibrium converged, its largest
    residuals within the solver's tolerances (0.01 N, 0.001 N m); the tracked coordinates stay within
    2 degrees (rad) or 2 mm of the trial, the subtalar joints within 5 and the toes within 10 degrees
    (the hinge model's CMC1 tracks all within 0.5 degrees here: the 6-DOF knees' secondary motions,
    tibial rotations of several degrees, turn the feet under ground reactions whose centres of
    pressure were placed for the hinge model's feet, and the feet's weak joints follow least)."""
    from knee_ocp.knee import EquilibriumSettings

    res, _ = run
    tol = EquilibriumSettings()
    assert len(res.windows) == 3 and not res.infeasible_windows
    for k in res.knees:
        assert k.time.size == 3 and k.converged.all(), k.messages
        assert k.max_force.max() <= tol.force_tolerance and k.max_moment.max() <= tol.moment_tolerance
    err = np.abs(res.position_error).max(axis=0)
    subtalar = np.array([n.startswith("subtalar") for n in res.task_names])
    toes = np.array([n.startswith("mtp") for n in res.task_names])
    moves = np.array([n in ("pelvis_tx", "pelvis_ty", "pelvis_tz") for n in res.task_names])
    assert subtalar.sum() == toes.sum() == 2 and moves.sum() == 3
    assert err[moves].max() < 2e-3
    worst = {n: round(float(np.degrees(e)), 2) for n, e in zip(res.task_names, err) if np.degrees(e) > 1.0}
    rest = ~(subtalar | toes | moves)
    assert err[rest].max() < np.radians(2.0) and err[subtalar].max() < np.radians(5.0), worst
    assert err[toes].max() < np.radians(10.0), worst


def _mesh_pose(model, data, pair):
    """The rigid mesh in the deformable mesh's frame, from the bodies' placements (no knee_ocp.knee)."""
    import pinocchio as pin

    from knee_ocp.model.kinematics import body_placement

    o_d = body_placement(model, data, pair.deformable_body) * pair.bMd
    o_r = body_placement(model, data, pair.rigid_body) * pair.bMr
    x = o_d.inverse() * o_r
    return np.concatenate([x.translation, pin.log3(x.rotation)])


def _blankevoort(strain, k, e_t):
    return np.where(strain <= 0, 0.0, np.where(strain <= e_t, k * strain ** 2 / (2 * e_t), k * (strain - e_t / 2)))


def test_contact_and_patella_balance_at_the_reported_pose(run, knees):
    """At each reported equilibrium of the loaded right knee: the muscle forces it used are CMC's
    reported tendon forces at that time; the reported tibiofemoral (total, medial, lateral) and
    patellofemoral forces are the elastic-foundation twin's at the reported pose; and the patella, a
    free body, is in force and moment balance under the reported muscle forces, its ligaments, its
    contact and its weight (within its inertia: 0.09 kg at gait accelerations)."""
    from knee_ocp.contact import compute_contact_reference
    from knee_ocp.model.kinematics import body_placement, forward_kinematics

    res, _ = run
    model, kn = knees
    knee = kn[0]
    series = res.knees[0]
    assert series.name == "knee_r"
    data = model.create_data()
    tf, pf = knee.pairs
    patella = next(b for b in model.spec.bodies if b.name == "patella_r")
    g = np.asarray(model.spec.gravity, float)
    for i, t in enumerate(series.time):
        k = int(np.argmin(np.abs(res.time - t)))
        assert abs(res.time[k] - t) < 1e-9
        reported = np.array([res.column(n)[k] for n in series.muscle_names])
        np.testing.assert_allclose(series.tension[i], reported, rtol=1e-9, atol=1e-9)
        qc = series.qc[i]
        forward_kinematics(model, data, qc)
        twin, _ = compute_contact_reference(tf.foundation, _mesh_pose(model, data, tf))
        ours = series.tibiofemoral[i]
        ref = [np.linalg.norm(twin.total.force), np.linalg.norm(twin.medial.force), np.linalg.norm(twin.lateral.force)]
        np.testing.assert_allclose(ours, ref, rtol=2e-3, atol=0.5)
        assert ours[0] > 500.0   # loading response: well above body weight / 2
        pf_twin, _ = compute_contact_reference(pf.foundation, _mesh_pose(model, data, pf))
        assert series.patellofemoral[i] == pytest.approx(np.linalg.norm(pf_twin.total.force), rel=2e-3, abs=0.5)
        # Newton on the patella (world frame, moments about its origin)
        o_p = body_placement(model, data, "patella_r")
        force = patella.mass * g
        moment = np.cross(o_p.rotation @ np.asarray(patella.com, float), force)
        o_d = o_p * pf.bMd
        f_c = o_d.rotation @ pf_twin.total.force
        force = force + f_c
        moment = moment + o_d.rotation @ pf_twin.total.moment + np.cross(o_d.translation - o_p.translation, f_c)

        def pull(point, toward, tension, origin=o_p.translation):
            d = toward - point
            f = tension * d / np.linalg.norm(d)
            return f, np.cross(point - origin, f)

        for name, tension in zip(series.muscle_names, series.tension[i]):
            points = next(path for p, path in model.spec.muscles if p.name == name).points
            on = [j for j, p in enumerate(points) if p.body == "patella_r"]
            if not on:
                continue
            j = on[0]
            world = [body_placement(model, data, p.body).act(np.asarray(p.location, float)) for p in points]
            f, m = pull(world[j], world[j - 1], tension)
            force, moment = force + f, moment + m
        lm = knee.ligaments
        for n, spec in enumerate(lm.specs):
            a, b = spec.path.points
            if "patella_r" not in (a.body, b.body):
                continue
            pa = body_placement(model, data, a.body).act(np.asarray(a.location, float))
            pb = body_placement(model, data, b.body).act(np.asarray(b.location, float))
            strain = np.linalg.norm(pb - pa) / lm.slack_length[n] - 1.0
            tension = float(_blankevoort(strain, lm.linear_stiffness[n], lm.transition_strain[n]))
            f, m = pull(pa, pb, tension) if a.body == "patella_r" else pull(pb, pa, tension)
            force, moment = force + f, moment + m
        scale = np.linalg.norm(f_c)
        assert scale > 100.0
        assert np.linalg.norm(force) < 3.0, (t, force)          # N, against a contact of hundreds
        assert np.linalg.norm(moment) < 0.15, (t, moment)       # N m


def test_contact_equals_the_hinge_joint_reaction_under_the_same_forces(run, trial):
    """CMC6's muscle and reserve forces and tracked kinematics applied to the hinge variant of the same
    model: its joint reaction on the tibia (the 1-DOF tibiofemoral force) is within 10 % of the loaded
    right knee's elastic-foundation contact force (about 5 BW here; the 6-DOF knee adds its
    ligaments' tension and carries the quadriceps through its own patella)."""
    from knee_ocp.analysis.jr_tool import run_joint_reaction
    from knee_ocp.analysis.knee_contact import knee_contact
    from knee_ocp.io import read_sto

    res, out = run
    hinge, paths, _ = trial
    forces = read_sto(out / "walk_Actuation_force.sto")
    jr = run_joint_reaction(hinge, out / "walk_Kinematics_q.sto", forces, paths["external_loads"],
                            [paths["reserves"]], joint_names=["knee_r"], apply_on_bodies=["child"],
                            express_in_frame=["child"], time_range=(float(forces.time[0]), float(forces.time[-1])))
    one_dof = knee_contact(jr, "knee_r", "r", res.body_weight)
    series = res.knees[0]
    ref = np.interp(series.time, one_dof.time, one_dof.total)
    ratio = series.tibiofemoral[:, 0] / ref
    print(f"\nCMC6 EF contact / hinge joint reaction under CMC6's forces, right knee: {ratio.round(3)}")
    assert np.all(series.tibiofemoral[:, 0] > 2.0 * res.body_weight)
    assert np.all(np.abs(ratio - 1.0) < 0.10)


def test_output_files(run):
    from knee_ocp.io import read_sto

    res, out = run
    contact = read_sto(out / "walk_knee_contact.sto")
    series = res.knees[0]
    np.testing.assert_allclose(contact.time, series.time, atol=1e-9)
    total = contact.column("knee_r_total_N")
    np.testing.assert_allclose(total, series.tibiofemoral[:, 0], rtol=1e-6)
    np.testing.assert_allclose(contact.column("knee_r_total_BW"), total / res.body_weight, rtol=1e-6)
    both = contact.column("knee_r_medial_N") + contact.column("knee_r_lateral_N")
    assert np.all(both >= total - 1e-6)   # magnitudes of the compartments' vectors
    secondary = read_sto(out / "walk_knee_secondary.sto")
    assert secondary.in_degrees is True
    np.testing.assert_allclose(secondary.column("knee_rotation_r"), np.degrees(series.secondary[:, 1]), atol=1e-6)
    np.testing.assert_allclose(secondary.column("knee_tx_r"), series.secondary[:, 2], atol=1e-9)
    assert np.all(secondary.column("knee_r_converged") == 1.0)
    kin = read_sto(out / "walk_Kinematics_q.sto")
    # the secondary coordinates over time follow the equilibria (at each window start exactly)
    k = [int(np.argmin(np.abs(kin.time - t))) for t in series.time]
    np.testing.assert_allclose(kin.column("knee_rotation_r")[k], np.degrees(series.secondary[:, 1]), atol=1e-6)
    summary = json.loads((out / "walk_summary.json").read_text())
    assert summary["knee_model"] == "quasi-static"
    assert [k["joint"] for k in summary["knees"]] == ["knee_r", "knee_l"]
    assert all(k["not_converged"] == [] for k in summary["knees"])


def test_cli_cmc6_and_bad_input(trial, tmp_path, capsys):
    """``knee-ocp cmc --knee-6dof quasi-static`` on the default model's files: one window, the knee
    summary printed; tasks on a secondary coordinate and ``--knee-6dof`` with ``--setup`` are refused
    before anything runs."""
    from knee_ocp.cli import main
    from knee_ocp.default_model import build_default_model
    from knee_ocp.solvers.cmc_tool import run_cmc

    _, paths, _ = trial
    model_dir = tmp_path / "model"
    assert main(["model", "build", "--knee", "6dof", "--out", str(model_dir)]) == 0
    out = tmp_path / "out"
    argv = ["cmc", "--model", str(model_dir / "knee_ocp_default.json"), "--desired-kinematics",
            str(paths["coordinates"]), "--external-loads", str(paths["external_loads"]), "--force-set",
            str(paths["reserves"]), "--start", "0.50", "--end", "0.55", "--out", str(out), "--name", "w",
            "--knee-6dof", "quasi-static"]
    capsys.readouterr()
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "knee_r (quasi-static): 1 equilibria, 0 not converged" in text and "BW" in text
    assert (out / "w_knee_contact.sto").is_file() and (out / "w_knee_secondary.sto").is_file()
    assert main(["cmc", "--setup", str(paths["coordinates"]), "--knee-6dof", "quasi-static"]) == 2
    assert "--knee-6dof runs without --setup" in capsys.readouterr().err
    from knee_ocp.default_model.knee6dof import default_knee_model
    from knee_ocp.io.cmc_files import CMCJointTask

    model = build_default_model(knee="6dof")
    kn = [default_knee_model(model, "r")]
    bad = [CMCJointTask(name="knee_tx_r", coordinate="knee_tx_r", on=True, weight=1.0, active=True, kp=100.0,
                        kv=20.0, ka=1.0)]
    with pytest.raises(InputError, match="knee_tx_r"):
        run_cmc(model, paths["coordinates"], bad, None, [paths["reserves"]], time_range=(0.3, 0.35), knees=kn)
