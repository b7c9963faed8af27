"""CMC6 (quasi-static 6-DOF knee) on the JAM DM model's gait trial, against static optimization.

    python benchmarks/bench_cmc6_dm.py [--shared ../shared/data] [--start 2.42] [--end 3.12] [--out DIR]
                                       [--forward-windows 3]

Grand Challenge patient DM (right TKA; ``jam/gc6-dm``): ``DM.osim`` (6-DOF right knee with 149
ligament bundles and the implant's elastic-foundation contacts, free patella; 44 right-leg muscles),
trial ``DM_ngait_og1`` (markers, ground reactions), ``DM_reserve_actuators.xml`` as reserves and
pelvis residuals (the file's own ``pelvis_*_reserve``, optimal force 1 N or N m: no others are added).

1. Desired kinematics: OpenSim's InverseKinematicsTool (spawned process; the model without the JAM
   plugin components) over the CMC range with a 0.3 s margin (the 6 Hz filter pads 60 samples), into a temporary folder.
   Markers both on the model and in the trial, those with data (the epicondyle and malleolus markers
   are static-trial ones: zero in this trial), weights of ``tests/osim_reference_ik.py``: pelvis and
   foot landmarks 10, trunk and shoulders 1, thigh/shank clusters and arms 1; left out: R_Knee_Medial
   (misplaced in DM.osim, 1.17 m from the femur), R_Thigh_Lateral (8.6 cm RMS from its trial marker
   at every frame: misplaced), the patella markers (their bones' coordinates are locked in IK). The
   knee's eleven secondary coordinates and the left patella's three locked, at the seated pose (the
   knee's passive equilibrium at the model's default pose, knee_ocp). Printed: marker RMS and max
   error per frame (OpenSim's best practice: RMS < 2 cm, max < 4 cm), and the knee flexion against the
   fluoroscopic knee flexion (another trial of DM; matched by % of the gait cycle from right heel
   strike, cycle = the time between the two left-plate strikes).
2. CMC6: ``run_cmc(..., knees=[right knee])``, every free coordinate tracked (``tracking_tasks``, kp
   100, kv 20), desired kinematics filtered at 6 Hz, the left patella locked (nothing acts on it),
   the first equilibrium from the seated pose.
3. CMC6 forward (``knee_mode="forward"``, :mod:`knee_ocp.solvers.cmc6_forward`) over the first
   ``--forward-windows`` windows from ``--start`` (its windows cost tens of seconds on DM): seconds per
   window, the integrator's work, and its contact and secondary coordinates against the
   quasi-static run's at the same window starts.
4. SO: static optimization at CMC6's window starts with the knee condensed as in CMC6's windows, and
   the knee's contact from its equilibrium under SO's muscle forces
   (:meth:`~knee_ocp.solvers.cmc6.QuasiStaticKneeCMC.static_optimization`).

Printed: per window time, % of stance, CMC6 and SO tibiofemoral contact (total, medial, lateral; N
and BW), the equilibrium's seconds and iterations; peak and mean, RMSE and R² between them; seconds
per window. DM has no measured knee forces in this data set: nothing here is a validation against
measurement.

Measured (default range 2.42-3.12 s, 66 windows; machine shared, load average about 4 on 2 cores):
IK over the stance's 87 frames marker RMS 1.38 cm mean / 1.43 cm max, max error 3.77 / 3.92 cm
(the trunk markers 2.7-3.8 cm off); knee flexion 23.8 deg at its loading-response peak against the
fluoroscopy's 12.3 (RMS difference 8.7 deg over stance: another trial, and skin-mounted clusters).
CMC6 0 infeasible windows, 66/66 equilibria converged (6.6 iterations mean), 8.2 s per window of
which the knee equilibrium 2.3 s; knee flexion within 0.75 deg (without the tendon continuity 4.4);
the left leg, driven by reserves only, and the toes least: mtp_l 13.8, ankle_l 7.5, mtp_r 6.9 deg.
Tibiofemoral contact CMC6 peak 2.64 BW (30 % of stance), mean 1.83; SO 2.39 / 1.49; RMSE 0.40 BW,
R² 0.29 (medial 0.22 BW / 0.71, lateral 0.19 BW / 0.03). SO's equilibria 64/66 converged (at
2.45-2.46 s, heel strike with the medial compartment unloaded: 0.17-0.23 N left).

CMC6 forward (``--start 2.45 --end 2.51 --forward-windows 2``, machine shared): 80 s per window
(integration 67 s: 337 right-hand sides and 6 Jacobians per window, each right-hand side evaluating
DM's 149 ligament bundles and implant contacts) against the quasi-static run's 20 s per window over
the same two windows; knee_flex_r within 0.37 deg (quasi-static 0.17); tibiofemoral contact at the
second window start 1038 N against the quasi-static 1147 (-9.5 %), the patella's rotation 2.1 deg
and tilt 1.4 deg apart, the tibia's within 0.63 deg and 0.06 mm.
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

from knee_ocp.analysis.metrics import coefficient_of_determination  # noqa: E402

from tests.dm_inputs import HEEL_STRIKE, TOE_OFF, dm_model, fluoroscopic_flexion, ik_inputs  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shared", default=str(REPO.parent / "shared" / "data"))
    ap.add_argument("--start", type=float, default=2.42)
    ap.add_argument("--end", type=float, default=3.12)
    ap.add_argument("--out", help="keep the results here (default: a temporary folder)")
    ap.add_argument("--forward-windows", type=int, default=3,
                    help="windows of CMC6's forward-dynamics mode from --start (0: none)")
    args = ap.parse_args()
    import pinocchio as pin

    from knee_ocp.io import read_sto
    from knee_ocp.solvers.cmc_tool import run_cmc, tracking_tasks
    from tests.osim_reference_ik import inverse_kinematics

    root = Path(args.shared) / "jam/gc6-dm"
    model, knee, seat = dm_model(root)
    t_ik = (max(args.start - 0.3, 0.75), min(args.end + 0.3, 3.9))   # the filter pads 60 samples
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(args.out or tmp)
        out.mkdir(parents=True, exist_ok=True)
        ctx = mp.get_context("spawn")
        t = time.perf_counter()
        model_path, trc, weights, locked = ik_inputs(root, model, knee, seat, *t_ik)
        with ProcessPoolExecutor(max_workers=1, mp_context=ctx) as pool:
            ik = pool.submit(inverse_kinematics, model_path, trc, str(out / "ik"), *t_ik, weights, locked).result()
        s_ik = time.perf_counter() - t
        motion = read_sto(ik["mot"])
        t = time.perf_counter()
        loads = root / "experimental_data/motion_analysis/DM_ngait_og1_external_loads.xml"
        res = run_cmc(model, ik["mot"], tracking_tasks(model, 100.0, [knee]), None, [root / "DM_reserve_actuators.xml"],
                      external_loads=loads, time_range=(args.start, args.end), lowpass_hz=6.0, knees=[knee],
                      knee_start=seat, out_dir=out / "cmc6", name="dm", progress=True)
        s6 = time.perf_counter() - t
        so = res.controller.static_optimization()
        fd = None
        if args.forward_windows > 0:
            t_f = args.start + 0.03 + (args.forward_windows + 1) * 0.01 + 1e-9
            t = time.perf_counter()
            fd = run_cmc(model, ik["mot"], tracking_tasks(model, 100.0, [knee]), None,
                         [root / "DM_reserve_actuators.xml"], external_loads=loads, time_range=(args.start, t_f),
                         lowpass_hz=6.0, knees=[knee], knee_start=seat, out_dir=out / "cmc6_forward", name="dm",
                         progress=True, knee_mode="forward")
            sf = time.perf_counter() - t
    bw = res.body_weight
    n = len(res.windows)
    print(f"CPU {platform.processor() or platform.machine()}, Python {platform.python_version()}, "
          f"pin {pin.__version__}")
    print(f"JAM DM, trial og1, right stance {HEEL_STRIKE:.3f}-{TOE_OFF:.3f} s; CMC6 {args.start:g}-{args.end:g} s; "
          f"BW = {bw:.1f} N")
    stance = (ik["time"] >= HEEL_STRIKE) & (ik["time"] <= TOE_OFF)
    print(f"\nIK (OpenSim, {len(ik['markers'])} markers, {s_ik:.1f} s): over the stance's {stance.sum()} frames marker "
          f"RMS {100 * ik['rms'][stance].mean():.2f} cm mean, {100 * ik['rms'][stance].max():.2f} cm max; max error "
          f"{100 * ik['max'][stance].mean():.2f} cm mean, {100 * ik['max'][stance].max():.2f} cm max "
          f"(goals RMS < 2 cm, max < 4 cm)")
    worst = np.argsort(ik["marker_rms"])[::-1][:4]
    print("  largest per-marker RMS: " + ", ".join(f"{ik['markers'][i]} {100 * ik['marker_rms'][i]:.1f} cm"
                                                  for i in worst))
    tk = np.asarray(motion.time)
    sel = (tk >= HEEL_STRIKE) & (tk <= TOE_OFF)
    flex = motion.column("knee_flex_r")[sel]
    fluoro = fluoroscopic_flexion(root, tk[sel])
    lr = tk[sel] < HEEL_STRIKE + 0.3 * (TOE_OFF - HEEL_STRIKE)
    print(f"  knee flexion over stance, IK vs fluoroscopy (deg): loading-response peak {flex[lr].max():.1f} vs "
          f"{fluoro[lr].max():.1f}; mean {flex.mean():.1f} vs {fluoro.mean():.1f}; RMS difference "
          f"{np.sqrt(np.mean((flex - fluoro) ** 2)):.1f}, R2 {coefficient_of_determination(flex, fluoro):.2f} (another trial, matched by % "
          "cycle)")
    k6, ks = res.knees[0], so.knees[0]
    err = np.degrees(np.abs(res.position_error).max(axis=0))
    worst = np.argsort(err)[::-1][:4]
    print(f"\nCMC6: {n} windows, {len(res.infeasible_windows)} infeasible, {s6:.1f} s = {s6 / max(n, 1):.2f} s per "
          "window "
          f"(QP {res.solve_seconds:.1f} s, integration {res.integrate_seconds:.1f} s, knee equilibria "
          f"{res.knee_seconds:.1f} s = {res.knee_seconds / max(n, 1):.2f} s per window)")
    print(f"  equilibria: {int(k6.converged.sum())}/{k6.time.size} converged, largest residuals "
          f"{k6.max_force.max():.2g} N, "
          f"{k6.max_moment.max():.2g} N m, iterations mean {k6.iterations.mean():.1f} max {k6.iterations.max()}")
    at = res.error_time[np.argmax(np.abs(res.position_error), axis=0)]
    knee_err = np.degrees(np.abs(res.position_error[1:, res.task_names.index("knee_flex_r")]))
    print("  max |pErr| deg: " + ", ".join(f"{res.task_names[i]} {err[i]:.2f} (t {at[i]:.2f} s)" for i in worst) +
          f"; knee_flex_r median {np.median(knee_err):.2f}, max {knee_err.max():.2f}")
    print(f"SO: {so.time.size} times, {sum(s != 'PROXQP_SOLVED' for s in so.status)} not solved, largest |A x - tau| "
          f"{so.constraint_residual.max():.2g}, {so.seconds:.1f} s; equilibria "
          f"{int(ks.converged.sum())}/{ks.time.size} "
          f"converged")
    print("\ntibiofemoral contact per window start: CMC6 | SO (N; BW)")
    print(f"{'t s':>7}{'% st':>6}{'CMC6 tot':>10}{'med':>7}{'lat':>7}{'BW':>6}{'SO tot':>9}{'med':>7}{'lat':>7}"
          f"{'BW':>6}"
          f"{'eq s':>6}{'it':>4}")
    for i, t in enumerate(k6.time):
        c, o = k6.tibiofemoral[i], ks.tibiofemoral[i]
        pct = (t - HEEL_STRIKE) / (TOE_OFF - HEEL_STRIKE) * 100
        print(f"{t:7.3f}{pct:6.0f}{c[0]:10.0f}{c[1]:7.0f}{c[2]:7.0f}{c[0] / bw:6.2f}{o[0]:9.0f}{o[1]:7.0f}{o[2]:7.0f}"
              f"{o[0] / bw:6.2f}{k6.seconds[i]:6.2f}{k6.iterations[i]:4d}")
    print(f"\n{'(BW)':<10}{'peak':>7}{'mean':>7}{'med mean':>9}{'lat mean':>9}")
    for label, s in (("CMC6", k6), ("SO", ks)):
        v = s.tibiofemoral / bw
        print(f"{label:<10}{v[:, 0].max():7.2f}{v[:, 0].mean():7.2f}{v[:, 1].mean():9.2f}{v[:, 2].mean():9.2f}")
    a, b = k6.tibiofemoral / bw, ks.tibiofemoral / bw
    for j, part in enumerate(("total", "medial", "lateral")):
        rmse = np.sqrt(np.mean((a[:, j] - b[:, j]) ** 2))
        print(f"CMC6 vs SO {part:<8}: RMSE {rmse:.2f} BW, R2 {coefficient_of_determination(a[:, j], b[:, j]):.2f}")
    print("(DM has no measured knee forces in this data set; medial/lateral: the insert's compartments)")
    if fd is not None:
        _forward(fd, sf, res, k6, bw)
    return 0


def _forward(fd, seconds, qs, k6, bw):
    """CMC6's forward mode against the quasi-static run at the same window starts."""
    n = len(fd.windows)
    kf = fd.knees[0]
    print(f"\nCMC6 forward: {n} windows, {len(fd.infeasible_windows)} infeasible, {seconds:.1f} s = "
          f"{seconds / max(n, 1):.2f} s per window (integration {fd.integrate_seconds / max(n, 1):.2f} s per window; "
          f"{fd.integrator['right_hand_sides_per_window']:.0f} right-hand sides, "
          f"{fd.integrator['jacobians_per_window']:.1f} Jacobians per window; {fd.integrator['method']}, rtol "
          f"{fd.integrator['rtol']:g})")
    knee_err = np.degrees(np.abs(fd.position_error[1:, fd.task_names.index("knee_flex_r")]))
    print(f"  knee_flex_r |pErr| max {knee_err.max():.2f} deg (quasi-static over the same windows "
          f"{np.degrees(np.abs(qs.position_error[1:n + 1, qs.task_names.index('knee_flex_r')])).max():.2f})")
    rot = fd.controller.knees[0].knee.rotational
    print(f"{'t s':>7}{'fwd tot':>9}{'med':>7}{'lat':>7}{'qs tot':>9}{'med':>7}{'lat':>7}{'d %':>7}  secondary |d| max")
    for i, t in enumerate(k6.time[:n]):
        j = int(np.argmin(np.abs(kf.time - t)))
        if abs(kf.time[j] - t) > 1e-9:
            continue
        a, b = kf.tibiofemoral[j], k6.tibiofemoral[i]
        d = np.abs(kf.secondary[j] - k6.secondary[i])
        print(f"{t:7.3f}{a[0]:9.0f}{a[1]:7.0f}{a[2]:7.0f}{b[0]:9.0f}{b[1]:7.0f}{b[2]:7.0f}"
              f"{100 * (a[0] - b[0]) / b[0]:7.2f}  "
              + ", ".join(f"{nm} {v * (np.degrees(1) if r else 1e3):.2f}" for nm, v, r in zip(kf.secondary_names, d, rot)))
    print(f"  (translations mm, rotations deg; forward contact at every output sample: peak "
          f"{np.nanmax(kf.tibiofemoral[:, 0]) / bw:.2f} BW over {kf.time.size} samples)")


if __name__ == "__main__":
    sys.exit(main())
