"""``reelpick calibrate``: camera intrinsics and eye-in-hand hand-eye from a chessboard.

    reelpick calibrate intrinsics IMAGE... --pattern 9x6 --square-mm 25 --output camera.yaml [--json]
    reelpick calibrate hand-eye (--sim | --config cell.yaml) --pattern 9x6 --square-mm 25
        [--poses N] --output handeye.yaml [--dataset-out DIR] [--json]
    reelpick calibrate hand-eye --dataset DIR --camera camera.yaml --pattern 9x6 --square-mm 25
        [--output handeye.yaml] [--json]

Nothing is written unless the calibration succeeded.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``calibrate`` and its ``intrinsics`` / ``hand-eye`` subcommands."""
    parser = sub.add_parser("calibrate", help="camera intrinsics and hand-eye calibration from a chessboard",
                            description="Camera intrinsics and eye-in-hand hand-eye calibration from a chessboard.")
    kinds = parser.add_subparsers(dest="kind", required=True, metavar="KIND")

    intr = kinds.add_parser("intrinsics", help="camera matrix and distortion from chessboard images")
    intr.add_argument("images", nargs="+", metavar="IMAGE", help="chessboard images of one camera")
    _board_args(intr)
    intr.add_argument("--output", required=True, help="camera_info YAML to write")
    intr.add_argument("--json", action="store_true", help="print the result as JSON")

    he = kinds.add_parser("hand-eye", help="cam2flange (eye-in-hand) from chessboard views at several arm poses")
    source = he.add_mutually_exclusive_group(required=True)
    source.add_argument("--sim", action="store_true", help="run the routine on the simulated cell")
    source.add_argument("--config", help="cell config YAML: run the routine on that cell, from the board view "
                        "the arm is in now (its hand-eye file only plans the poses)")
    source.add_argument("--dataset", help="solve offline from a dataset directory (poses.csv and images)")
    _board_args(he)
    he.add_argument("--camera", help="camera_info YAML (required with --dataset)")
    he.add_argument("--poses", type=int, default=20, help="number of robot poses of the routine (default 20)")
    he.add_argument("--output", help="hand-eye YAML to write (required for the routine)")
    he.add_argument("--dataset-out", help="directory to save the captured dataset in")
    he.add_argument("--seed", type=int, default=0, help="seed of the simulated cell (with --sim)")
    he.add_argument("--json", action="store_true", help="print the result as JSON")
    parser.set_defaults(func=run)


def _board_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--pattern", required=True, help="inner corners COLSxROWS, e.g. 9x6")
    parser.add_argument("--square-mm", type=float, required=True, help="square side, mm")


def run(args: argparse.Namespace) -> int:
    """Dispatch to the chosen calibration; returns the exit status."""
    if args.kind == "intrinsics":
        return _run_intrinsics(args)
    return _run_hand_eye(args)


def _run_intrinsics(args: argparse.Namespace) -> int:
    from calibration.camera_info import save_camera_info
    from calibration.chessboard import parse_pattern
    from calibration.intrinsics import calibrate_images

    pattern = parse_pattern(args.pattern, args.square_mm)
    result = calibrate_images(args.images, pattern)
    save_camera_info(result.model, args.output)
    if args.json:
        print(json.dumps(result.to_dict(), indent=2))
    else:
        print(f"RMS {result.rms_px:.4f} px over {len(result.views_used)} views "
              f"(fx {result.model.K[0, 0]:.2f} px, fy {result.model.K[1, 1]:.2f} px); wrote {args.output}")
        for r in result.rejected:
            print(f"  left out {r.view}: {r.reason}", file=sys.stderr)
    return 0


def _run_hand_eye(args: argparse.Namespace) -> int:
    from calibration.chessboard import parse_pattern
    from cell.errors import DeviceError, InputError

    pattern = parse_pattern(args.pattern, args.square_mm)
    if args.dataset is not None:
        if args.camera is None:
            raise InputError("--dataset needs --camera camera.yaml (the intrinsics the images were taken with)")
        return _solve_offline(args, pattern)
    if args.output is None:
        raise InputError("the hand-eye routine needs --output handeye.yaml")
    if args.poses < 1:
        raise InputError(f"--poses must be at least 1, got {args.poses}")
    try:
        return _run_routine(args, pattern)
    except DeviceError as exc:
        print(f"reelpick calibrate: device error, the arm was stopped: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1


def _solve_offline(args: argparse.Namespace, pattern) -> int:
    from calibration.camera_info import load_camera_info
    from calibration.handeye_file import save_hand_eye
    from calibration.handeye_views import solve_dataset

    camera = load_camera_info(args.camera)
    result = solve_dataset(args.dataset, pattern, camera)
    if args.output:
        save_hand_eye(result.cam2flange, args.output, result.quality(), method=result.method)
    _report(args, result.to_dict(), args.output)
    return 0


def _run_routine(args: argparse.Namespace, pattern) -> int:
    from calibration.dataset import write_dataset
    from calibration.handeye_file import save_hand_eye
    from calibration.handeye_views import solve_views
    from calibration.routine import RoutineSettings, run_routine
    from motion.pose import pose_error

    if args.sim:
        from fakes.camera import NOMINAL_CAM2FLANGE
        from fakes.cell import open_sim_cell

        cell = open_sim_cell(seed=args.seed, board=True)
        devices, view_joints, planning = cell.devices, cell.board_view_joints, NOMINAL_CAM2FLANGE
        # the simulated arm stands still the moment it arrives
        settings = RoutineSettings(settle_s=0.0, workspace=cell.config.motion.workspace())
    else:
        from cell.assembly import open_devices
        from cell.config import load_config

        config = load_config(args.config)
        cell = devices = open_devices(config)
        # The arm's pose now is the taught board view; the current hand-eye file only plans the poses.
        view_joints, planning = devices.arm.joints(), devices.cam2flange
        settings = RoutineSettings(workspace=config.motion.workspace())
    try:
        capture = run_routine(devices.arm, devices.camera, devices.kinematics, devices.camera_model, pattern,
                              view_joints, planning, args.poses, seed=args.seed, settings=settings)
        if args.dataset_out:
            write_dataset(args.dataset_out, capture.images, capture.flange2base)
        result = solve_views(capture.names, capture.flange2base, capture.views, capture.reasons, pattern,
                             devices.camera_model)
        answer = result.to_dict()
        if args.sim:
            dt, dr = pose_error(result.cam2flange, cell.true_cam2flange)
            answer["truth_error"] = {"translation_mm": dt * 1e3, "rotation_deg": float(np.rad2deg(dr))}
        save_hand_eye(result.cam2flange, args.output, result.quality(), method=result.method)
    finally:
        cell.close()
    _report(args, answer, args.output)
    return 0


def _report(args: argparse.Namespace, answer: dict, output: str | None) -> None:
    for doubt in answer.get("warnings", []):
        print(f"reelpick calibrate: warning: {doubt}", file=sys.stderr)
    if args.json:
        print(json.dumps(answer, indent=2))
        return
    t = answer["cam2flange"]["translation_m"]
    sc, dis = answer["target2base_scatter"], answer["methods_disagreement"]
    print(f"cam2flange translation [{t[0]:.5f}, {t[1]:.5f}, {t[2]:.5f}] m, rotation vector "
          f"{[round(v, 6) for v in answer['cam2flange']['rotation_vector']]} rad ({answer['method']})")
    print(f"{answer['views_used']} views used, {len(answer['views_rejected'])} rejected; target2base scatter "
          f"{sc['rotation_deg']:.3f} deg, {sc['translation_mm']:.2f} mm; methods disagree by "
          f"{dis['rotation_deg']:.3f} deg, {dis['translation_mm']:.2f} mm")
    if "truth_error" in answer:
        te = answer["truth_error"]
        print(f"error against the simulated truth: {te['translation_mm']:.3f} mm, {te['rotation_deg']:.4f} deg")
    for r in answer["views_rejected"]:
        print(f"  left out {r['view']}: {r['reason']}", file=sys.stderr)
    if output:
        print(f"wrote {output}")
