"""``knee-ocp cmc``: computed muscle control (OpenSim CMCTool setups run unchanged, or a model and a
motion with a generated task set); with ``--knee-6dof quasi-static``, CMC6: the model's 6-DOF knees'
secondary coordinates in quasi-static equilibrium every window (:mod:`knee_ocp.solvers.cmc6`); with
``--knee-6dof forward``, integrated with their inertia (:mod:`knee_ocp.solvers.cmc6_forward`)."""

from __future__ import annotations


def register(sub) -> None:
    s = sub.add_parser("cmc", help="computed muscle control (OpenSim CMCTool setups, or a model and a motion)")
    s.add_argument("--setup", help="CMCTool setup XML; without it give --model, --desired-kinematics, --start, "
                                   "--end and --out (tasks: --tasks, or every free coordinate at --kp)")
    s.add_argument("--model", help="the .osim model (overrides the setup's); with --knee-6dof also a default-model "
                                   "description DIR/knee_ocp_default.json (knee-ocp model build --knee 6dof) or "
                                   "'default'")
    s.add_argument("--desired-kinematics", help="desired kinematics .sto/.mot (overrides the setup's)")
    s.add_argument("--external-loads", help="ExternalLoads XML (without --setup)")
    s.add_argument("--tasks", help="CMC task set XML (without --setup; default: every free coordinate)")
    s.add_argument("--kp", type=float, default=100.0,
                   help="position gain of the generated tasks (kv = 2 sqrt(kp)); default 100")
    s.add_argument("--constraints", help="control constraints XML (without --setup)")
    s.add_argument("--force-set", action="append", default=[], help="reserve/residual force set XML (repeatable)")
    s.add_argument("--lowpass", type=float, default=6.0,
                   help="low-pass cut-off of the desired kinematics, Hz (without --setup; -1: none)")
    s.add_argument("--name", default="cmc", help="prefix of the output files (without --setup)")
    s.add_argument("--kinematics-in-degrees", choices=("yes", "no"), default=None,
                   help="override the desired kinematics' inDegrees header (RRA outputs of older OpenSim "
                        "say no but hold degrees)")
    s.add_argument("--start", type=float, default=None, help="initial time, s (default: the setup's)")
    s.add_argument("--end", type=float, default=None, help="final time, s (default: the setup's)")
    s.add_argument("--out", default=None, help="results folder (default: the setup's)")
    s.add_argument("--knee-6dof", choices=("quasi-static", "forward"), default=None,
                   help="CMC6 (without --setup): the model's 6-DOF knees (ligaments, elastic-foundation contact) "
                        "untracked, their secondary coordinates solved from quasi-static equilibrium at every "
                        "window start (quasi-static), or integrated with their inertia by Radau (forward: "
                        "slower, the contact at every output sample); adds NAME_knee_contact.sto and "
                        "NAME_knee_secondary.sto")
    s.add_argument("--lock", action="append", default=[], metavar="COORDINATE",
                   help="lock a coordinate at its default value (repeatable), e.g. the JAM DM model's left patella "
                        "pf_l_r3, pf_l_tx, pf_l_ty, which nothing acts on")
    s.set_defaults(func=run)


def run(args) -> int:
    import numpy as np

    from knee_ocp.errors import InputError
    from knee_ocp.io.setup import read_cmc_setup
    from knee_ocp.solvers.cmc_tool import run_cmc_setup

    degrees = None if args.kinematics_in_degrees is None else args.kinematics_in_degrees == "yes"
    if args.knee_6dof is not None and args.setup is not None:
        raise InputError("--knee-6dof runs without --setup", fix="give --model, --desired-kinematics, --start, --end, "
                                                                 "--out (and --external-loads, --force-set)")
    if args.setup is None:
        missing = [f"--{n.replace('_', '-')}" for n in ("model", "desired_kinematics", "start", "end", "out")
                   if getattr(args, n) is None]
        if missing:
            raise InputError(f"without --setup, give {', '.join(missing)}",
                             fix="or run an OpenSim CMCTool setup with --setup")
        res = _run_without_setup(args, degrees)
    else:
        setup = read_cmc_setup(args.setup)
        t0 = setup.initial_time if args.start is None else args.start
        t1 = setup.final_time if args.end is None else args.end
        if t1 <= t0:
            raise InputError(f"end {t1:g} s is not after start {t0:g} s", fix="give --start before --end")
        res = run_cmc_setup(args.setup, args.out, model_file=args.model,
                            desired_kinematics_file=args.desired_kinematics, kinematics_in_degrees=degrees,
                            time_range=(t0, t1), progress=True)
    n = max(len(res.windows), 1)
    print(f"cmc: {len(res.windows)} windows, {len(res.infeasible_windows)} infeasible, QP {res.solve_seconds:.2f} s, "
          f"integration {res.integrate_seconds:.2f} s, wall {res.wall_seconds:.1f} s "
          f"({res.wall_seconds / n:.2f} s per window)")
    for k in getattr(res, "knees", ()):
        bad = int(np.sum(~k.converged))
        peak = np.nanmax(k.tibiofemoral[:, 0]) if k.time.size else float("nan")
        if res.knee_model == "forward":
            print(f"  {k.name} (forward): {k.time.size} samples, largest net secondary load of the ligaments, "
                  f"contacts and muscles {np.max(k.max_force, initial=0):.2g} N / {np.max(k.max_moment, initial=0):.2g} "
                  f"N m; peak tibiofemoral contact {peak:.0f} N ({peak / res.body_weight:.2f} BW)")
            continue
        print(f"  {k.name} (quasi-static): {k.time.size} equilibria, {bad} not converged, largest residuals "
              f"{np.max(k.max_force, initial=0):.2g} N / {np.max(k.max_moment, initial=0):.2g} N m, "
              f"{np.sum(k.seconds) / n:.2f} s per window; peak tibiofemoral contact {peak:.0f} N "
              f"({peak / res.body_weight:.2f} BW)")
    print(f"wrote {', '.join(str(f) for f in res.files)}")
    return 0


def _run_without_setup(args, degrees):
    from pathlib import Path

    from knee_ocp.errors import InputError
    from knee_ocp.model import load_osim
    from knee_ocp.solvers.cmc_tool import run_cmc, tracking_tasks

    if args.end <= args.start:
        raise InputError(f"end {args.end:g} s is not after start {args.start:g} s", fix="give --start before --end")
    for label in ("model", "desired_kinematics", "external_loads", "tasks", "constraints"):
        f = getattr(args, label)
        if label == "model" and args.knee_6dof is not None and str(f).lower() == "default":
            continue
        if f is not None and not Path(f).is_file():
            raise InputError(f"--{label.replace('_', '-')} file not found", path=f, fix="check the path")
    knees = ()
    if args.knee_6dof is not None:
        from knee_ocp.solvers.cmc6 import model_knees

        model, knees = model_knees(args.model, args.lock)
        kind = "forward-dynamics" if args.knee_6dof == "forward" else "quasi-static"
        print(f"cmc6: {kind} knees {', '.join(k.primary_names[0] for k in knees)} "
              f"({sum(k.n_secondary for k in knees)} secondary coordinates, not tracked)", flush=True)
    elif str(args.model).lower().endswith(".json"):
        from knee_ocp.model import load_description

        model = load_description(Path(args.model).with_suffix(".urdf"), args.model)
    else:
        model = load_osim(args.model)
    if args.lock and not knees:
        from knee_ocp.model import lock_coordinates

        model = lock_coordinates(model, args.lock)
    tasks = args.tasks if args.tasks is not None else tracking_tasks(model, args.kp, knees)
    return run_cmc(model, args.desired_kinematics, tasks, args.constraints, args.force_set, False,
                   args.external_loads, (args.start, args.end), lowpass_hz=None if args.lowpass < 0 else args.lowpass,
                   kinematics_in_degrees=degrees, out_dir=args.out, name=args.name, progress=True, knees=knees,
                   knee_mode=args.knee_6dof or "quasi-static")
