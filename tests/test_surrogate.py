"""Contact surrogates on the JAM DM implant: designs, sample store, Kriging and MLP against the
elastic-foundation model they replace, CasADi derivatives, files and bad input."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from knee_ocp.contact import compute_contact
from knee_ocp.contact.surrogate import (ContactProblem, SampleStore, SurrogateRangeWarning, AdaptiveSurrogate,
                                        evaluate_poses, fit_kriging, fit_mlp, gait_trajectory, latin_hypercube,
                                        load_surrogate, motion_design, sample, seat_trajectory)
from knee_ocp.contact.surrogate.accuracy import accuracy
from knee_ocp.contact.surrogate.features import InputFeatures, PoseChain
from knee_ocp.errors import InputError

DM = "jam/gc6-dm/DM.osim"
WALK = "jam/opensim-jam/examples/walking/results/comak/walking_kinematics.sto"


@pytest.fixture(scope="module")
def dm(shared_data):
    """The DM problem and a few frames of the COMAK walking knee kinematics, seated at 1500 N, 60 % medial."""
    problem = ContactProblem.from_osim(shared_data / DM)
    walk = gait_trajectory(shared_data / WALK, problem.input_names, problem.default_input)
    return problem, seat_trajectory(problem, walk[::22])


@pytest.fixture(scope="module")
def fitted(dm, tmp_path_factory):
    """Both surrogates fitted on 400 motion samples, and a held-out set of 80 drawn the same way."""
    problem, traj = dm
    root = tmp_path_factory.mktemp("fit")
    train = SampleStore(root / "train", problem)
    sample(problem, train, motion_design(traj, 400, seed=0), batch_size=100, workers=0)
    test = SampleStore(root / "test", problem)
    sample(problem, test, motion_design(traj, 80, seed=7), batch_size=80, workers=0)
    samples = train.load()
    kriging = fit_kriging(samples, problem.describe(), problem.input_names, n_hyper=250, restarts=0)
    mlp = fit_mlp(samples, problem.describe(), problem.input_names, hidden=(32, 32), max_iter=1500)
    usable = samples.usable()
    points = InputFeatures.for_problem(problem, "points", usable.poses[~usable.apart].mean(axis=0))
    mlp_points = fit_mlp(samples, problem.describe(), problem.input_names, hidden=(32, 32), max_iter=1500,
                         features=points, split=True)
    kriging_mlp = fit_kriging(samples, problem.describe(), problem.input_names, kernel="rbf", n_hyper=150,
                              restarts=0, trend=mlp, n_points=150)
    held = test.load().usable()
    models = {"kriging": kriging, "mlp": mlp, "mlp_points": mlp_points, "kriging_mlp": kriging_mlp}
    return models, held.select(np.all([m.in_range(held.inputs) for m in models.values()], axis=0))


def test_latin_hypercube_has_one_point_per_stratum():
    lower, upper = np.array([-1.0, 0, 0, 0, 0, -2]), np.array([1.0, 1, 2, 3, 4, 2])
    d = latin_hypercube(lower, upper, 40, seed=3)
    strata = np.floor((d.inputs - lower) / (upper - lower) * 40).astype(int)
    for j in range(6):
        assert sorted(strata[:, j]) == list(range(40))
    with pytest.raises(InputError, match="empty"):
        latin_hypercube(upper, lower, 10)


@pytest.mark.shared_data
def test_pose_map_is_the_models_implant_placement(dm, shared_data):
    from tests.test_contact_implants import dm_default_pose

    problem, _ = dm
    np.testing.assert_allclose(problem.poses(problem.default_input)[0], dm_default_pose(shared_data), atol=1e-12)
    x = problem.default_input + np.array([0.3, 0.02, -0.05, 1e-3, -2e-3, 1e-3])
    np.testing.assert_allclose(problem.inputs_of(problem.poses(x))[0], x, atol=1e-9)


@pytest.mark.shared_data
def test_seated_gait_frames_carry_the_stated_load(dm):
    problem, traj = dm
    out = evaluate_poses(problem, problem.poses(traj))["outputs"]
    np.testing.assert_allclose(-out[:, 1], 1500.0, rtol=1e-3)        # total compression, N
    np.testing.assert_allclose(-out[:, 7], 900.0, rtol=2e-3)         # 60 % on the medial side


@pytest.mark.shared_data
def test_stored_samples_are_the_elastic_foundation_and_apart_ones_are_labelled(dm, tmp_path):
    problem, traj = dm
    store = SampleStore(tmp_path / "s", problem)
    design = motion_design(traj, 60, spread=[0.05, 0.01, 0.05, 2e-3, 1.5e-3, 2e-3], seed=1)
    run = sample(problem, store, design, batch_size=25, workers=0)
    assert run.n_batches == 3 and run.n_computed == 3
    s = store.load()
    assert s.n == 60 and list(s.ids) == list(range(60))
    model, data = problem.foundation(), problem.foundation().create_data()
    for k in (0, 17, 59):
        r = compute_contact(model, data, problem.poses(design.inputs[k])[0], too_deep="flag")
        np.testing.assert_allclose(s.outputs[k, :6], r.total.wrench, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(s.outputs[k, 6:9], r.medial.force, rtol=1e-12, atol=1e-9)
    assert s.apart.any() and (~s.apart).any()
    np.testing.assert_array_equal(s.apart, s.outputs[:, 14] == 0)
    assert np.all(s.outputs[s.apart, :12] == 0) and np.all(np.isnan(s.centres[s.apart]))
    # the same design again computes nothing; a different problem cannot open the store
    assert sample(problem, store, design, batch_size=25, workers=0).n_computed == 0
    other = ContactProblem(problem.rigid, problem.deformable, 2 * problem.modulus, problem.poisson,
                           problem.thickness, problem.medial, pose_map=problem.pose_map)
    with pytest.raises(InputError, match="modulus"):
        SampleStore(tmp_path / "s", other)


@pytest.mark.shared_data
def test_dask_local_cluster_gives_the_serial_samples(dm, tmp_path):
    from distributed import LocalCluster

    problem, traj = dm
    design = motion_design(traj, 90, seed=2)
    serial = SampleStore(tmp_path / "serial", problem)
    sample(problem, serial, design, batch_size=30, workers=0)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        store = SampleStore(tmp_path / "dask", problem)
        run = sample(problem, store, design, batch_size=30, scheduler=cluster.scheduler_address)
    assert run.backend == "dask" and run.n_computed == 3
    a, b = serial.load(), store.load()
    np.testing.assert_array_equal(a.ids, b.ids)
    np.testing.assert_array_equal(a.outputs, b.outputs)
    np.testing.assert_array_equal(a.apart, b.apart)


@pytest.mark.shared_data
def test_killed_worker_loses_nothing(dm, tmp_path):
    import threading
    import time

    import psutil

    problem, traj = dm
    design = motion_design(traj, 240, seed=4)
    store = SampleStore(tmp_path / "pool", problem)
    before = {p.pid for p in psutil.Process().children(recursive=True)}
    result = {}
    thread = threading.Thread(target=lambda: result.update(run=sample(problem, store, design, batch_size=10,
                                                                      workers=2)))
    thread.start()
    killed = None
    deadline = time.monotonic() + 120
    while killed is None and time.monotonic() < deadline and thread.is_alive():
        if store.done(0):   # at least one batch stored: the workers are busy with the others
            workers = [p for p in psutil.Process().children(recursive=True)
                       if p.pid not in before and "spawn_main" in " ".join(p.cmdline())]
            if workers:
                killed = workers[0].pid
                workers[0].kill()
        time.sleep(0.05)
    thread.join(300)
    assert killed is not None, "the run ended before a worker could be killed"
    run = result["run"]
    assert run.n_restarts >= 1 and len(store.missing(0, 10)) == 0
    s = store.load()
    assert list(s.ids) == list(range(240))   # nothing lost, nothing twice
    ref = evaluate_poses(problem, problem.poses(design.inputs[::37]))
    np.testing.assert_array_equal(s.outputs[::37], ref["outputs"])


@pytest.mark.shared_data
def test_killed_run_resumes_where_it_stopped(dm, shared_data, tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "w"
    cmd = [sys.executable, "-m", "knee_ocp.cli", "surrogate", "sample", str(shared_data / DM), "--out", str(out),
           "--motion", str(shared_data / WALK), "--every", "37", "--n", "200", "--batch", "10", "--workers", "0"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and len(list(out.glob("chunk_*.npz"))) < 3 and proc.poll() is None:
            time.sleep(0.05)
        os.killpg(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    n_before = len(list(out.glob("chunk_*.npz")))
    assert 3 <= n_before < 20
    for chunk in out.glob("chunk_*.npz"):   # every stored chunk is whole (a kill mid-write leaves a temp file)
        with np.load(chunk) as z:
            assert len(z["ids"]) == 10
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert f"{20 - n_before} batches computed, {n_before} already stored" in done.stdout
    s = SampleStore(out).load()
    assert list(s.ids) == list(range(200))
    problem = ContactProblem.from_osim(shared_data / DM)
    np.testing.assert_array_equal(s.outputs[::23], evaluate_poses(problem, s.poses[::23])["outputs"])


@pytest.mark.shared_data
def test_kriging_mean_and_variance_equal_scikit_learns(fitted):
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import ConstantKernel, Matern, WhiteKernel

    models, held = fitted
    k = models["kriging"]
    kernel = ConstantKernel(k.signal, "fixed") * Matern(k.length_scales, "fixed", nu=2.5) + \
        WhiteKernel(k.nugget, "fixed")
    targets = k.alpha_targets()
    gp = GaussianProcessRegressor(kernel, optimizer=None).fit(k.train_u, targets)
    u = k.to_unit(held.inputs[:20])
    mean, std = gp.predict(u, return_std=True)
    ours, our_std = k.predict_std(held.inputs[:20])
    np.testing.assert_allclose(ours, mean * k.y_scale + k.y_mean, rtol=1e-7, atol=1e-6 * k.y_scale.max())
    # scikit-learn's std includes the nugget (observation noise); ours is the latent function's
    np.testing.assert_allclose(our_std[:, 1] ** 2 + k.nugget * k.y_scale[1] ** 2, (std[:, 1] * k.y_scale[1]) ** 2,
                               rtol=1e-6)


@pytest.mark.shared_data
def test_kriging_of_the_mlp_residual_is_the_mlp_plus_scikit_learns_gp_of_its_residual(fitted, tmp_path):
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

    models, held = fitted
    k, mlp = models["kriging_mlp"], models["mlp"]
    assert k.n_train == 150 and k.trend is mlp
    kernel = ConstantKernel(k.signal, "fixed") * RBF(k.length_scales, "fixed") + WhiteKernel(k.nugget, "fixed")
    gp = GaussianProcessRegressor(kernel, optimizer=None).fit(k.train_u, k.alpha_targets())
    x = held.inputs[:20]
    mean, std = gp.predict(k.to_model(x), return_std=True)
    ours, our_std = k.predict_std(x)
    expected = mlp.predict(x) + mean * k.y_scale + k.y_mean
    expected[:, 0:3] = expected[:, 6:9] + expected[:, 9:12]   # not split: no-op; split: the compartments' sum
    np.testing.assert_allclose(ours, expected, rtol=1e-7, atol=1e-6 * k.y_scale.max())
    np.testing.assert_allclose(our_std[:, 1] ** 2 + k.nugget * k.y_scale[1] ** 2, (std[:, 1] * k.y_scale[1]) ** 2,
                               rtol=1e-6)
    # the residual Kriging corrects the MLP, it does not spoil it, and its file carries the MLP
    both = accuracy(ours, held.outputs[:20]), accuracy(mlp.predict(x), held.outputs[:20])
    assert both[0].rmse[1] <= 1.05 * both[1].rmse[1]
    again = load_surrogate(k.save(tmp_path / "kriging_mlp.npz"))
    np.testing.assert_array_equal(again.predict(held.inputs), k.predict(held.inputs))
    assert again.trend.features is again.features or again.features.space == "joint"


def test_variable_projection_fits_better_than_scikit_learns_lbfgs_and_its_output_layer_is_least_squares():
    """Same net (16x16 tanh), same iterations, on a smooth 3-input function: the hidden layers by L-BFGS
    with the output layer solved exactly (ours) fit it more closely than plain L-BFGS on every layer
    (scikit-learn's MLPRegressor); our output layer is the least-squares fit on our hidden layer."""
    import warnings

    from sklearn.neural_network import MLPRegressor

    from knee_ocp.contact.surrogate.mlp import train_mlp

    rng = np.random.default_rng(1)
    u = rng.uniform(-1, 1, (400, 3))
    t = np.column_stack([np.sin(2 * u[:, 0]) * np.exp(u[:, 1]), (u[:, 0] + 0.5 * u[:, 2]) ** 2 - u[:, 1]])
    t = (t - t.mean(axis=0)) / t.std(axis=0)
    ws, bs, info = train_mlp(u, t, (16, 16), max_iter=400, seed=0, ridge=0.0)
    h = u
    for w, b in zip(ws[:-1], bs[:-1]):
        h = np.tanh(h @ w + b)
    ours = h @ ws[-1] + bs[-1]
    lstsq = np.linalg.lstsq(np.column_stack([h, np.ones(len(h))]), t, rcond=None)[0]
    np.testing.assert_allclose(np.vstack([ws[-1], bs[-1]]), lstsq, rtol=1e-6, atol=1e-8)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        net = MLPRegressor(hidden_layer_sizes=(16, 16), activation="tanh", solver="lbfgs", alpha=0.0, max_iter=400, tol=0.0,
                           random_state=0).fit(u, t)
    rmse = [np.sqrt(np.mean((y - t) ** 2)) for y in (ours, net.predict(u))]
    assert rmse[0] < 0.5 * rmse[1]


@pytest.mark.shared_data
@pytest.mark.parametrize("kind", ["kriging", "mlp"])
def test_surrogate_accuracy_on_held_out_dm_samples(fitted, kind):
    models, held = fitted
    acc = accuracy(models[kind].predict(held.inputs), held.outputs)
    scale = np.sqrt((held.outputs ** 2).mean(axis=0))
    assert held.n >= 40
    # with 400 samples: total compression within 4 % (Kriging) / 8 % (MLP) of its RMS, moments within 10 %
    assert acc.rmse[1] < (0.04 if kind == "kriging" else 0.08) * scale[1]
    assert np.all(acc.rmse[3:6] < 0.1 * scale[3:6] + 0.05)


@pytest.mark.shared_data
def test_condyle_points_fit_is_as_accurate_and_sums_the_compartments(fitted):
    models, held = fitted
    joint = accuracy(models["mlp"].predict(held.inputs), held.outputs)
    points = accuracy(models["mlp_points"].predict(held.inputs), held.outputs)
    # same network, same samples, same iterations, fitted on the condyle points instead of the joint
    # coordinates. Measured (points vs joint compression RMSE): 564 vs 746 N over the whole held-out set
    # and 486 vs 515 N over its samples under 5 kN (this small design reaches 100 kN); with the ray walk
    # before its first-crossing check the second pair was 469 vs 344 N: the ranking depends on a few
    # deep samples, so only comparable accuracy is asserted
    assert points.rmse[1] < 1.5 * joint.rmse[1]
    assert joint.rmse[1] < 1.5 * points.rmse[1]
    y = models["mlp_points"].predict(held.inputs[:5])
    np.testing.assert_allclose(y[:, 0:3], y[:, 6:9] + y[:, 9:12], rtol=1e-12, atol=1e-9)


@pytest.mark.shared_data
def test_pose_chain_is_the_models_kinematics_in_numpy_and_casadi(dm):
    problem, traj = dm
    pose_map = problem.pose_map
    chain = PoseChain.from_pose_map(pose_map)
    x = traj[:4] + np.random.default_rng(3).uniform(-0.02, 0.02, (4, 6))
    ref = np.array([pose_map.placement(xi).homogeneous for xi in x])   # pinocchio forward kinematics
    np.testing.assert_allclose(chain.placements(x), ref, atol=1e-12)
    pose = InputFeatures.for_problem(problem, "pose")
    np.testing.assert_allclose(pose(x), problem.poses(x), atol=1e-12)
    points = InputFeatures.for_problem(problem, "points")
    z = points(x)
    expect = np.einsum("nij,kj->nki", ref[:, :3, :3], points.points) + ref[:, None, :3, 3]
    np.testing.assert_allclose(z, expect.reshape(4, 9), atol=1e-12)
    import casadi as ca

    xs = ca.MX.sym("x", 6)
    for feats in (pose, points):
        f = ca.Function("f", [xs], [feats.casadi(xs), ca.jacobian(feats.casadi(xs), xs)])
        value, jac = (np.array(v) for v in f(x[0]))
        np.testing.assert_allclose(value[:, 0], feats(x[0])[0], atol=1e-12)
        fd = np.column_stack([(feats(x[0] + e)[0] - feats(x[0] - e)[0]) / 2e-6 for e in 1e-6 * np.eye(6)])
        np.testing.assert_allclose(jac, fd, atol=1e-7)


@pytest.mark.shared_data
def test_version_1_surrogate_files_still_load(fitted, tmp_path):
    import json

    models, held = fitted
    path = models["mlp"].save(tmp_path / "v2.npz")
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    header = json.loads(str(arrays.pop("header")))
    for key in ("features", "z_lower", "z_upper", "split"):
        header.pop(key)
    header["version"] = 1
    np.savez(tmp_path / "v1.npz", header=json.dumps(header), **arrays)
    old = load_surrogate(tmp_path / "v1.npz")
    np.testing.assert_array_equal(old.predict(held.inputs), models["mlp"].predict(held.inputs))
    header["version"] = 5
    np.savez(tmp_path / "v5.npz", header=json.dumps(header), **arrays)
    with pytest.raises(InputError, match="version 5"):
        load_surrogate(tmp_path / "v5.npz")


@pytest.mark.shared_data
@pytest.mark.parametrize("kind", ["kriging", "mlp", "mlp_points", "kriging_mlp"])
def test_casadi_function_equals_numpy_with_exact_jacobian(fitted, kind):
    s = fitted[0][kind]
    held = fitted[1]
    f = s.casadi_function(jacobian=True)
    value = s.casadi_function()
    for x in held.inputs[:3]:
        y, jac = (np.array(v) for v in f(x))
        np.testing.assert_allclose(y[:, 0], s.predict(x)[0], rtol=1e-7, atol=1e-6 * s.y_scale.max())
        fd = np.zeros_like(jac)
        h = 1e-5 * s.half_width
        for j in range(6):
            e = np.zeros(6)
            e[j] = h[j]
            fd[:, j] = (np.array(value(x + e)) - np.array(value(x - e)))[:, 0] / (2 * h[j])
        tol = 1e-5 * np.abs(fd).max(axis=1, keepdims=True) + 1e-9
        assert np.all(np.abs(jac - fd) <= tol)


@pytest.mark.shared_data
@pytest.mark.parametrize("kind", ["kriging", "mlp", "kriging_mlp"])
def test_single_precision_inference_stays_within_a_tenth_of_a_newton(fitted, kind):
    """The float32 batched mode against the float64 CasADi function (independent of the NumPy code)."""
    s = fitted[0][kind]
    x = fitted[1].inputs[:40]
    f = s.casadi_function()
    ref = np.array([np.array(f(xi))[:, 0] for xi in x])
    single = s.predict(x, precision="single")
    assert single.dtype == np.float64
    err = np.abs(single - ref)
    assert err[:, [0, 1, 2, 6, 7, 8, 9, 10, 11]].max() < 0.1        # N, against a 10 N goal
    assert err[:, 3:6].max() < 0.003                                  # N m, against 0.3 N m
    with pytest.raises(InputError, match="precision"):
        s.predict(x, precision="half")


@pytest.mark.shared_data
def test_casadi_is_not_imported_with_knee_ocp():
    import subprocess
    import sys

    code = "import sys, knee_ocp.contact.surrogate, knee_ocp.cli.surrogate; print('casadi' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True).stdout.strip() == "False"


@pytest.mark.shared_data
def test_saved_surrogate_round_trips_and_refuses_other_meshes_and_damage(fitted, dm, tmp_path):
    problem, _ = dm
    models, held = fitted
    for kind, s in models.items():
        path = s.save(tmp_path / f"{kind}.npz")
        loaded = load_surrogate(path, problem)
        np.testing.assert_array_equal(loaded.predict(held.inputs), s.predict(held.inputs))
    flipped = ContactProblem(problem.deformable, problem.rigid, problem.modulus, problem.poisson,
                             problem.thickness, problem.medial, pose_map=problem.pose_map)
    with pytest.raises(InputError, match="rigid_sha256"):
        load_surrogate(tmp_path / "mlp.npz", flipped)
    data = (tmp_path / "mlp.npz").read_bytes()
    (tmp_path / "cut.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match="corrupted"):
        load_surrogate(tmp_path / "cut.npz")
    (tmp_path / "text.npz").write_text("not a surrogate")
    with pytest.raises(InputError, match="corrupted or not a surrogate"):
        load_surrogate(tmp_path / "text.npz")


@pytest.mark.shared_data
def test_out_of_range_inputs_warn(fitted):
    s = fitted[0]["mlp"]
    x = s.upper + 0.5 * (s.upper - s.lower)
    with pytest.warns(SurrogateRangeWarning, match="outside the ranges"):
        s.predict(x)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        s.predict(s.centre)


@pytest.mark.shared_data
def test_adaptive_mode_falls_back_to_the_foundation_and_learns(fitted, dm):
    problem, _ = dm
    models, held = fitted
    _, std = models["kriging"].predict_std(held.inputs[:30])
    threshold = float(np.median(std[:, :3].max(axis=1)))   # about half the rows are unsure
    adaptive = AdaptiveSurrogate(models["kriging"], problem, threshold=threshold, moment_arm=1.0)
    r = adaptive.evaluate(held.inputs[:30])
    assert r.used_ef.any() and not r.used_ef.all()
    np.testing.assert_allclose(r.outputs[r.used_ef], held.outputs[:30][r.used_ef], rtol=1e-12, atol=1e-9)
    unsure = held.inputs[:30][r.used_ef]
    assert adaptive.refit() == len(unsure)
    again = adaptive.evaluate(unsure)
    assert not again.used_ef.any()   # now sure there, and right
    ef = held.outputs[:30][r.used_ef][:, :3]
    assert np.all(np.abs(again.outputs[:, :3] - ef) <= 0.02 * np.abs(ef).max() + 1.0)


@pytest.mark.shared_data
def test_a_kriging_fit_to_noise_is_flagged_and_refused_by_the_adaptive_mode(fitted, dm):
    """A Gaussian process whose likelihood picks length scales below the samples' spacing predicts a
    constant variance: the fit says so, and the adaptive mode (which ranks poses by it) refuses it."""
    import dataclasses

    from knee_ocp.contact.surrogate import UninformativeKrigingWarning

    problem, _ = dm
    models, held = fitted
    good = models["kriging"]
    assert not good.info["uninformative"] and good.info["sample_correlation"] > 0.5
    _, std = good.predict_std(held.inputs)
    assert std[:, 1].max() > 2 * std[:, 1].min()   # informative: sure near samples, unsure between them
    rng = np.random.default_rng(3)
    # loads that are the MLP's plus white noise: the MLP's residual carries no correlation
    noise = dataclasses.replace(held, outputs=models["mlp"].predict(held.inputs)
                                + rng.normal(0.0, 50.0, held.outputs.shape))
    with pytest.warns(UninformativeKrigingWarning, match="correlates no sample"):
        bad = fit_kriging(noise, problem.describe(), problem.input_names, kernel="rbf", n_hyper=80, restarts=0,
                          trend=models["mlp"])
    assert bad.info["uninformative"] and bad.info["sample_correlation"] < 0.05
    with pytest.raises(InputError, match="informative variance"):
        AdaptiveSurrogate(bad, problem)


@pytest.mark.shared_data
def test_all_apart_or_empty_sample_sets_are_refused(dm, tmp_path):
    problem, traj = dm
    store = SampleStore(tmp_path / "apart", problem)
    with pytest.raises(InputError, match="no samples"):
        store.load()
    lifted = traj.copy()
    lifted[:, 4] -= 0.01   # 10 mm apart
    sample(problem, store, motion_design(lifted, 20, seed=0), batch_size=20, workers=0)
    with pytest.raises(InputError, match="surfaces apart"):
        fit_mlp(store.load(), problem.describe(), problem.input_names)


@pytest.mark.shared_data
def test_cli_sample_fit_check_eval_agree_with_knee_ocp_contact(shared_data, tmp_path):
    from knee_ocp.cli import main
    from knee_ocp.contact.tables import read_poses

    w, s, d = tmp_path / "w", tmp_path / "s.npz", tmp_path / "check"
    assert main(["surrogate", "sample", str(shared_data / DM), "--out", str(w), "--motion",
                 str(shared_data / WALK), "--every", "37", "--n", "150", "--workers", "0"]) == 0
    assert main(["surrogate", "fit", str(w), "--kind", "mlp", "--hidden", "24,24", "--max-iter", "800",
                 "--out", str(s)]) == 0
    assert main(["surrogate", "check", str(s), "--out", str(d), "--n", "20", "--workers", "0"]) == 0
    poses, _ = read_poses(d / "test_poses.csv")
    geometry = shared_data / "jam/gc6-dm/Geometry"
    assert main(["contact", "--rigid", str(geometry / "Femoral Component contact.stl"), "--deformable",
                 str(geometry / "Tibial Insert contact.stl"), "--poses", str(d / "test_poses.csv"), "--modulus",
                 "46.3e6", "--poisson", "0.46", "--thickness", "0.005", "--mesh-units", "m", "--allow-open",
                 "--out", str(tmp_path / "ef.csv")]) == 0
    assert main(["surrogate", "eval", str(s), "--poses", str(d / "test_poses.csv"),
                 "--out", str(tmp_path / "sur.csv")]) == 0
    ef = np.loadtxt(tmp_path / "ef.csv", delimiter=",", skiprows=1)
    stored = np.loadtxt(d / "test_loads_ef.csv", delimiter=",", skiprows=1)
    sur = np.loadtxt(tmp_path / "sur.csv", delimiter=",", skiprows=1)
    assert ef.shape == stored.shape == sur.shape == (len(poses), 9)
    np.testing.assert_allclose(stored[:, :6], ef[:, :6], rtol=1e-6, atol=1e-6)   # check's EF = knee-ocp contact
    assert np.sqrt(np.mean((sur[:, 1] - ef[:, 1]) ** 2)) < 0.25 * np.sqrt(np.mean(ef[:, 1] ** 2))


def test_cli_without_a_model_samples_and_fits_the_default_knees_implant(tmp_path):
    """No model: the default knee's parametric implant along the default gait's knee flexion, seated to
    1500 N; the fitted surrogate reproduces held-out elastic-foundation loads (no shared data needed)."""
    from knee_ocp.cli import main

    w, s, d = tmp_path / "w", tmp_path / "s.npz", tmp_path / "check"
    assert main(["surrogate", "sample", "--out", str(w), "--every", "10", "--n", "150", "--workers", "0"]) == 0
    store = SampleStore(w)
    assert store.meta["problem"]["source"] == {"kind": "default_implant", "height": 1.75}
    assert main(["surrogate", "fit", str(w), "--kind", "mlp", "--hidden", "24,24", "--max-iter", "800",
                 "--out", str(s)]) == 0
    assert main(["surrogate", "check", str(s), "--out", str(d), "--n", "20", "--workers", "0"]) == 0
    assert main(["surrogate", "eval", str(s), "--poses", str(d / "test_poses.csv"),
                 "--out", str(tmp_path / "sur.csv")]) == 0
    ef = np.loadtxt(d / "test_loads_ef.csv", delimiter=",", skiprows=1)
    sur = np.loadtxt(tmp_path / "sur.csv", delimiter=",", skiprows=1)
    assert ef.shape == sur.shape and len(ef) >= 15
    assert 500.0 < np.median(-ef[:, 1]) < 4000.0   # compressive, around the seated 1500 N
    assert np.sqrt(np.mean((sur[:, 1] - ef[:, 1]) ** 2)) < 0.25 * np.std(ef[:, 1]) + 0.05 * np.abs(ef[:, 1]).mean()
    # a Kriging of that MLP's residual on 60 of the samples: loads from the same file, as accurate
    k = tmp_path / "k.npz"
    assert main(["surrogate", "fit", str(w), "--kind", "kriging", "--trend", str(s), "--points", "60",
                 "--n-hyper", "60", "--out", str(k)]) == 0
    assert load_surrogate(k).n_train == 60
    assert main(["surrogate", "eval", str(k), "--poses", str(d / "test_poses.csv"),
                 "--out", str(tmp_path / "kri.csv")]) == 0
    kri = np.loadtxt(tmp_path / "kri.csv", delimiter=",", skiprows=1)
    assert np.sqrt(np.mean((kri[:, 1] - ef[:, 1]) ** 2)) < 1.1 * np.sqrt(np.mean((sur[:, 1] - ef[:, 1]) ** 2))


def test_cli_fit_takes_the_designs_asked_for(tmp_path, capsys):
    """A folder holding two designs: ``fit --plans`` fits on the one named; an unknown plan is refused
    with the plans the folder holds, and nothing is written."""
    from knee_ocp.cli import main

    w = tmp_path / "w"
    for n, seed in ((40, 0), (30, 5)):
        assert main(["surrogate", "sample", "--out", str(w), "--every", "10", "--n", str(n), "--seed", str(seed),
                     "--workers", "0"]) == 0
    assert [k for k, _ in SampleStore(w).plans()] == [0, 1]
    out = tmp_path / "s.npz"
    assert main(["surrogate", "fit", str(w), "--kind", "mlp", "--hidden", "8", "--max-iter", "30", "--plans", "1",
                 "--out", str(out)]) == 0
    assert load_surrogate(out).info["n_train"] == 30
    assert main(["surrogate", "fit", str(w), "--kind", "mlp", "--hidden", "8", "--max-iter", "30",
                 "--out", str(tmp_path / "all.npz")]) == 0
    assert load_surrogate(tmp_path / "all.npz").info["n_train"] == 70
    capsys.readouterr()
    assert main(["surrogate", "fit", str(w), "--kind", "mlp", "--plans", "0,4", "--out", str(tmp_path / "x.npz")]) != 0
    err = capsys.readouterr().err
    assert "no plan 4" in err and "0: 40 samples" in err and "1: 30 samples" in err
    assert not (tmp_path / "x.npz").exists()


def test_default_implant_problem_is_the_default_knees_contact():
    """The surrogate's default problem is the contact pair of the default 6-DOF knee: equal loads at the
    seated gait poses (the knee's pair evaluated through its own foundation on the full insert mesh)."""
    from knee_ocp.contact.surrogate import implant_gait_trajectory, seat_trajectory
    from knee_ocp.default_model.knee6dof import CONTACT, default_implant
    from knee_ocp.contact.foundation import ElasticFoundation
    from knee_ocp.contact.mesh import SurfaceMesh

    problem = ContactProblem.default_implant()
    poses = seat_trajectory(problem, implant_gait_trajectory(n_frames=10), 1500.0, 0.6)
    implant = default_implant()
    full = ElasticFoundation(SurfaceMesh(np.asarray(implant.tibial_insert.vertices), np.asarray(implant.tibial_insert.faces),
                                         "insert", None, True),
                             SurfaceMesh(np.asarray(implant.femoral_component.vertices),
                                         np.asarray(implant.femoral_component.faces), "femoral", None, True),
                             CONTACT["modulus"], CONTACT["poisson"], CONTACT["thickness"],
                             medial=(np.zeros(3), np.array([0.0, 0.0, -1.0])), faces=implant.insert_articular)
    ours, data, theirs = problem.foundation(), problem.foundation().create_data(), full.create_data()
    for q in poses:
        a, b = compute_contact(ours, data, q), compute_contact(full, theirs, q)
        assert -a.total.force[1] == pytest.approx(1500.0, rel=1e-4)
        np.testing.assert_allclose(a.total.force, b.total.force, rtol=1e-9, atol=1e-6)
        np.testing.assert_allclose(a.medial.force, b.medial.force, rtol=1e-9, atol=1e-6)


def test_mesh_pose_surrogate_casadi_equals_numpy_with_exact_jacobian(tmp_path):
    """A surrogate of a mesh-pose problem (the default implant) in CasADi, on the pose and the condyle
    points: the NumPy prediction, and a Jacobian equal to central differences of it."""
    from knee_ocp.contact.surrogate import implant_gait_trajectory

    problem = ContactProblem.default_implant()
    traj = seat_trajectory(problem, implant_gait_trajectory(n_frames=6), 1500.0, 0.6)
    store = SampleStore(tmp_path / "w", problem)
    sample(problem, store, motion_design(traj, 80, problem.default_spread, seed=0), batch_size=80, workers=0)
    samples = store.load()
    x0 = samples.usable().inputs[3]
    for space in ("pose", "points"):
        features = InputFeatures.for_problem(problem, space, samples.usable().poses.mean(axis=0))
        s = fit_mlp(samples, problem.describe(), problem.input_names, hidden=(8,), max_iter=200, features=features,
                    split=True)
        f = s.casadi_function(jacobian=True)
        y, jac = (np.array(v) for v in f(x0))
        np.testing.assert_allclose(y.ravel(), s.predict(x0[None], check_range=False)[0], rtol=1e-10, atol=1e-8)
        h = 1e-7
        fd = np.column_stack([(s.predict((x0 + h * e)[None], check_range=False)[0] -
                               s.predict((x0 - h * e)[None], check_range=False)[0]) / (2 * h) for e in np.eye(6)])
        assert np.abs(jac - fd).max() <= 1e-5 * max(1.0, np.abs(fd).max())
