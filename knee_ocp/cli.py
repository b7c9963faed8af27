"""The ``knee-ocp`` command."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from knee_ocp.errors import InputError

__all__ = ["main"]


def _demo(args) -> int:
    from knee_ocp.demo.leg import write_leg_model, write_swing_motion
    from knee_ocp.model import load_osim
    from knee_ocp.muscles.analysis import muscle_analysis
    from knee_ocp.solvers.id_tool import run_inverse_dynamics

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    model_path = write_leg_model(out / "leg.osim")
    motion = write_swing_motion(out / "swing.mot")
    model = load_osim(model_path)
    idr = run_inverse_dynamics(model, motion, lowpass_hz=6.0, output=out / "leg_inverse_dynamics.sto")
    ma = muscle_analysis(model, motion, out_dir=out, name="leg", lowpass_hz=6.0)
    wall = time.perf_counter() - start
    knee = list(idr.labels).index("knee_angle_moment")
    j = list(ma.coordinate_names).index("knee_angle")
    lines = [
        f"model: {model}",
        f"inverse dynamics over {len(idr.time)} frames: peak |knee moment| "
        f"{np.abs(idr.tau[:, knee]).max():.2f} N m, solve {idr.solve_seconds * 1e3:.1f} ms",
        "knee moment arms (mm) at the first frame: "
        + ", ".join(f"{m} {1e3 * ma.moment_arm[0, i, j]:+.1f}" for i, m in enumerate(ma.muscle_names)),
        f"wall time {wall:.2f} s; results in {out}/",
    ]
    text = "\n".join(lines)
    (out / "summary.txt").write_text(text + "\n")
    print(text)
    return 0


def _id(args) -> int:
    from knee_ocp.model import load_osim
    from knee_ocp.solvers.id_tool import run_inverse_dynamics, run_inverse_dynamics_setup

    if args.setup:
        res = run_inverse_dynamics_setup(args.setup, args.out)
    else:
        if not (args.model and args.coordinates):
            raise InputError("give --setup, or --model and --coordinates")
        model = load_osim(args.model)
        out = Path(args.out or ".") / (args.name or "inverse_dynamics.sto")
        res = run_inverse_dynamics(model, args.coordinates, args.external_loads, args.lowpass,
                                   (args.start, args.end), out)
    print(f"wrote {res.output} ({len(res.time)} frames, {res.solve_seconds * 1e3:.1f} ms)")
    return 0


def _muscle_analysis(args) -> int:
    from knee_ocp.model import load_osim
    from knee_ocp.muscles.analysis import muscle_analysis

    model = load_osim(args.model)
    res = muscle_analysis(model, args.coordinates, args.out, args.name, args.lowpass, (args.start, args.end),
                          progress=True)
    print(f"wrote {len(res.files)} files to {args.out} ({len(res.time)} frames)")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="knee-ocp", description="Muscle and knee contact forces from OpenSim models.")
    sub = p.add_subparsers(dest="command", required=True)
    d = sub.add_parser("demo", help="run the embedded example (no data needed)")
    d.add_argument("--out", default="knee_ocp_demo")
    d.set_defaults(func=_demo)
    i = sub.add_parser("id", help="inverse dynamics (OpenSim InverseDynamicsTool setups run unchanged)")
    i.add_argument("--setup")
    i.add_argument("--model")
    i.add_argument("--coordinates")
    i.add_argument("--external-loads")
    i.add_argument("--lowpass", type=float, default=None)
    i.add_argument("--start", type=float, default=-np.inf)
    i.add_argument("--end", type=float, default=np.inf)
    i.add_argument("--out", default=None, help="results folder (default: the setup's)")
    i.add_argument("--name", default=None, help="output file name")
    i.set_defaults(func=_id)
    m = sub.add_parser("muscle-analysis", help="MuscleAnalysis-style lengths and moment arms")
    m.add_argument("--model", required=True)
    m.add_argument("--coordinates", required=True)
    m.add_argument("--out", required=True)
    m.add_argument("--name", default=None)
    m.add_argument("--lowpass", type=float, default=None)
    m.add_argument("--start", type=float, default=-np.inf)
    m.add_argument("--end", type=float, default=np.inf)
    m.set_defaults(func=_muscle_analysis)
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except InputError as exc:
        print(f"knee-ocp: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
