"""Eye-in-hand hand-eye solve: ``cam2flange`` from ``flange2base`` and ``target2cam`` pairs.

The board is fixed in the base, so for every view ``board2base = flange2base_i * cam2flange *
target2cam_i``. For two views i, j the robot motion ``B = flange2base_j^-1 * flange2base_i`` and
the camera motion ``A = target2cam_j * target2cam_i^-1`` satisfy ``B X = X A`` with
``X = cam2flange``: A and B are conjugate, so they share their rotation angle and their screw
pitch (translation along the rotation axis). These two invariants need no calibration; a view whose
motions to the others break them is an outlier and is dropped before the solve.

The solve is ``cv2.calibrateHandEye`` with the method passed by keyword (passed positionally the
fifth argument is an output slot and Tsai runs silently): Park by default, Daniilidis as a cross
check. Degenerate motion sets (too few views, pure translation, rotations about one axis only) and
plainly inconsistent data (poses that look inverted, images out of order, a moving board, views
that do not agree on one board pose) raise :class:`CalibrationError`; quality figures between
their warning and refusal levels (noisy data) come back as warnings with the result. Camera
translations off the robot's by one scale (a board of another size than ``--square-mm`` says, or
a focal length that far off) leave the rotation right and scale the translation: the pitch check
then allows for that scale, and the result carries a warning naming the implied square size.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import cv2
import numpy as np
import pinocchio as pin

from calibration.intrinsics import Rejected
from cell.errors import CalibrationError
from motion.pose import pose_error, rotation_angle

METHODS = {
    "park": cv2.CALIB_HAND_EYE_PARK,
    "daniilidis": cv2.CALIB_HAND_EYE_DANIILIDIS,
    "tsai": cv2.CALIB_HAND_EYE_TSAI,
    "horaud": cv2.CALIB_HAND_EYE_HORAUD,
    "andreff": cv2.CALIB_HAND_EYE_ANDREFF,
}
CROSS_CHECK = "daniilidis"

MIN_VIEWS = 6
MIN_ROTATION = np.deg2rad(5.0)  # robot motions must rotate at least this much somewhere ...
MIN_SECOND_AXIS = np.deg2rad(2.0)  # ... and spread this much (RMS) off their main rotation axis
PITCH_MIN_ANGLE = np.deg2rad(5.0)  # screw pitch compared only on motions rotating at least this much
ANGLE_TOLERANCE = np.deg2rad(0.5)  # a view is an outlier above max(this, factor * median) ...
PITCH_TOLERANCE = 0.002  # ... of rotation-angle (rad) or screw-pitch (m) mismatch
OUTLIER_FACTOR = 4.0
# Quality limits, (rotation rad, translation m): above the first a warning, above the second a refusal
# (the data is plainly wrong: shuffled images give ~8 deg / 15 mm median motion mismatch).
MOTION_MISMATCH = ((ANGLE_TOLERANCE, PITCH_TOLERANCE), (np.deg2rad(2.0), 0.010))  # median, over the views
SCATTER = ((np.deg2rad(1.0), 0.010), (np.deg2rad(3.0), 0.030))  # target2base RMS over the views
DISAGREEMENT = ((np.deg2rad(0.5), 0.005), (np.deg2rad(2.0), 0.020))  # Park against Daniilidis
MAX_CAMERA_OFFSET = 0.5  # m; a camera on a flange is not further from it
MAX_SCALE_ERROR = 0.03  # camera translations may be this fraction off the robot's (board size, intrinsics)
SCALE_SIGMAS = 4.0  # ... and only a scale error this many standard errors from 1 counts
SCALE_FIT_RESIDUAL = 0.005  # m RMS; above it a scale alone does not explain the motions


@dataclass(frozen=True)
class HandEyeResult:
    """Outcome of :func:`solve_hand_eye`.

    Attributes
    ----------
    cam2flange : pin.SE3
        The camera pose in the flange frame (the closed-form solve of ``method``).
    method : str
        Method of ``cam2flange`` (``cv2.calibrateHandEye``).
    cross_check : pin.SE3
        ``cam2flange`` from :data:`CROSS_CHECK`.
    target2base : pin.SE3
        Mean board pose in the base over the views used.
    residuals : dict[str, tuple[float, float]]
        Per view used: (rotation rad, translation m) of its ``target2base`` from the mean.
    rejected : list[Rejected]
        Views left out, in the order they were dropped.
    warnings : list[str]
        Doubts the solve does not refuse: quality figures above their warning level, a board
        scale the robot motions contradict.
    reprojection_px : dict[str, float] or None
        Per view used, the RMS error, px, of its corners against the board projected through
        ``(flange2base * cam2flange)^-1 * target2base``; None when solved from poses alone.
    """

    cam2flange: pin.SE3
    method: str
    cross_check: pin.SE3
    target2base: pin.SE3
    residuals: dict[str, tuple[float, float]]
    rejected: list[Rejected] = field(default_factory=list)
    reprojection_px: dict[str, float] | None = None
    warnings: list[str] = field(default_factory=list)

    @property
    def views_used(self) -> list[str]:
        return list(self.residuals)

    @property
    def scatter(self) -> tuple[float, float]:
        """RMS over the views of the ``target2base`` deviation: (rotation rad, translation m)."""
        r = np.array(list(self.residuals.values()))
        return float(np.sqrt(np.mean(r[:, 0] ** 2))), float(np.sqrt(np.mean(r[:, 1] ** 2)))

    @property
    def disagreement(self) -> tuple[float, float]:
        """Difference between the method and the cross check: (rotation rad, translation m)."""
        dt, dr = pose_error(self.cam2flange, self.cross_check)
        return dr, dt

    def quality(self) -> dict:
        """Quality figures in user units (deg, mm), as the hand-eye file and the CLI report them."""
        sr, st = self.scatter
        dr, dt = self.disagreement
        pixels = {} if self.reprojection_px is None else {
            "reprojection_rms_px": float(np.sqrt(np.mean(np.square(list(self.reprojection_px.values()))))),
        }
        return {
            "views_used": len(self.residuals),
            "views_rejected": [r.to_dict() for r in self.rejected],
            "target2base_scatter": {"rotation_deg": float(np.rad2deg(sr)), "translation_mm": st * 1e3},
            "methods_disagreement": {"rotation_deg": float(np.rad2deg(dr)), "translation_mm": dt * 1e3},
            "warnings": list(self.warnings),
            **pixels,
            "view_residuals": {k: {"rotation_deg": float(np.rad2deg(v[0])), "translation_mm": v[1] * 1e3,
                                   **({} if self.reprojection_px is None
                                      else {"reprojection_px": float(self.reprojection_px[k])})}
                               for k, v in self.residuals.items()},
        }

    def to_dict(self) -> dict:
        """The ``--json`` answer of ``reelpick calibrate hand-eye``."""
        return {
            "cam2flange": {"translation_m": [float(v) for v in self.cam2flange.translation],
                           "rotation_vector": [float(v) for v in pin.log3(self.cam2flange.rotation)]},
            "method": self.method,
            **self.quality(),
        }


def _screw(M: pin.SE3) -> tuple[float, float]:
    """Rotation angle (rad) and screw pitch (translation along the rotation axis, m) of a motion."""
    angle = rotation_angle(M.rotation)
    if angle < 1e-9:
        return 0.0, float(np.linalg.norm(M.translation))
    axis = pin.log3(M.rotation) / angle
    return angle, float(abs(np.dot(axis, M.translation)))


def motion_mismatch(flange2base: list[pin.SE3], target2cam: list[pin.SE3],
                    camera_scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Pairwise invariant mismatches, each (N, N): rotation angle (rad) and screw pitch (m, NaN when unusable).

    Needs no calibration: for a consistent pair of views both are zero up to noise. The camera's
    pitches are multiplied by ``camera_scale`` (the board scale the robot motions imply).
    """
    n = len(flange2base)
    d_angle = np.zeros((n, n))
    d_pitch = np.full((n, n), np.nan)
    for i in range(n):
        for j in range(i + 1, n):
            a_angle, a_pitch = _screw(target2cam[j] * target2cam[i].inverse())
            b_angle, b_pitch = _screw(flange2base[j].inverse() * flange2base[i])
            d_angle[i, j] = d_angle[j, i] = abs(a_angle - b_angle)
            if min(a_angle, b_angle) >= PITCH_MIN_ANGLE:
                d_pitch[i, j] = d_pitch[j, i] = abs(camera_scale * a_pitch - b_pitch)
    return d_angle, d_pitch


def reject_outliers(names: list[str], flange2base: list[pin.SE3], target2cam: list[pin.SE3],
                    camera_scale: float = 1.0) -> tuple[list[int], list[Rejected], str | None]:
    """Indices of the views that agree with each other, the views dropped (worst first), and a doubt.

    A view's score is the median mismatch of its motions to all other kept views (camera pitches
    times ``camera_scale``); the worst view goes while its score exceeds both the absolute
    tolerance and :data:`OUTLIER_FACTOR` times the median score. The doubt (or None) says when the
    median score of the views kept is above the warning level of :data:`MOTION_MISMATCH`.

    Raises
    ------
    CalibrationError
        The motions disagree as a whole (not one bad view), above the refusal level: images and
        poses out of order, a moving board.
    """
    d_angle, d_pitch = motion_mismatch(flange2base, target2cam, camera_scale)
    keep = list(range(len(names)))
    rejected: list[Rejected] = []
    while True:
        sub_a = d_angle[np.ix_(keep, keep)]
        sub_p = d_pitch[np.ix_(keep, keep)]
        np.fill_diagonal(sub_a, np.nan)
        score_a = np.nanmedian(sub_a, axis=1)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # rows without a usable pitch
            score_p = np.nanmedian(sub_p, axis=1)
        score_p = np.nan_to_num(score_p, nan=0.0)
        med_a, med_p = float(np.median(score_a)), float(np.median(score_p))
        level = _level(med_a, med_p, MOTION_MISMATCH)
        figures = f"{np.rad2deg(med_a):.2f} deg rotation angle, {med_p * 1e3:.1f} mm screw pitch"
        if level == 2:
            raise CalibrationError(
                f"the camera motions do not match the robot motions (median mismatch {figures}): images and "
                "poses out of order, the board moved, or a wrong --square-mm")
        lim_a = max(ANGLE_TOLERANCE, OUTLIER_FACTOR * med_a)
        lim_p = max(PITCH_TOLERANCE, OUTLIER_FACTOR * med_p)
        badness = np.maximum(score_a / lim_a, score_p / lim_p)
        worst = int(np.argmax(badness))
        if badness[worst] <= 1.0 or len(keep) <= MIN_VIEWS:
            doubt = None if level == 0 else (
                f"the camera motions match the robot motions only to {figures} (median): noisy robot poses, "
                "corners or intrinsics")
            return keep, rejected, doubt
        rejected.append(Rejected(names[keep[worst]], (
            f"outlier: its motions' rotation angles differ by {np.rad2deg(score_a[worst]):.2f} deg and screw "
            f"pitches by {score_p[worst] * 1e3:.1f} mm (median) from the camera's")))
        del keep[worst]


def _level(rotation: float, translation: float, limits: tuple) -> int:
    """0 within the warning limits, 1 above them, 2 above the refusal limits (``limits`` as :data:`SCATTER`)."""
    (warn_r, warn_t), (refuse_r, refuse_t) = limits
    if rotation > refuse_r or translation > refuse_t:
        return 2
    return int(rotation > warn_r or translation > warn_t)


def check_motion_set(flange2base: list[pin.SE3]) -> None:
    """Raise :class:`CalibrationError` if the robot motions cannot determine ``cam2flange``.

    Too few views, (almost) pure translation, or rotations about a single axis only.
    """
    n = len(flange2base)
    if n < MIN_VIEWS:
        raise CalibrationError(f"hand-eye needs at least {MIN_VIEWS} views with the board, got {n}")
    ref = flange2base[0].rotation
    rotvecs = np.array([pin.log3(ref.T @ F.rotation) for F in flange2base])
    rotvecs -= rotvecs.mean(axis=0)
    spread = np.linalg.svd(rotvecs, compute_uv=False) / np.sqrt(n)
    largest = max(rotation_angle(a.rotation.T @ b.rotation) for a in flange2base for b in flange2base)
    if largest < MIN_ROTATION:
        raise CalibrationError(
            f"degenerate motion set: the flange rotates at most {np.rad2deg(largest):.1f} deg between views "
            "(pure translation); rotate it about at least two axes")
    if spread[1] < MIN_SECOND_AXIS:
        raise CalibrationError(
            f"degenerate motion set: the flange rotates about one axis only (spread about a second axis "
            f"{np.rad2deg(spread[1]):.2f} deg RMS); rotate it about at least two axes")


def motion_scale(flange2base: list[pin.SE3], target2cam: list[pin.SE3],
                 R_cam2flange: np.ndarray) -> tuple[float, float, float]:
    """Scale of the camera translations that fits the robot motions best, its standard error and the fit's RMS residual, m.

    Least squares over all view pairs of ``(R_B - I) t_X - s R_X t_A = -t_B`` (``B X = X A``,
    unknowns ``t_X`` and ``s``) with the rotation ``R_X`` known: the robot's translations are
    metric, so ``s`` is the factor by which the board (``--square-mm``) or the focal length is off.
    """
    rows, rhs = [], []
    n = len(flange2base)
    for i in range(n):
        for j in range(i + 1, n):
            B = flange2base[j].inverse() * flange2base[i]
            A = target2cam[j] * target2cam[i].inverse()
            rows.append(np.hstack([B.rotation - np.eye(3), -(R_cam2flange @ A.translation)[:, None]]))
            rhs.append(-B.translation)
    M, b = np.vstack(rows), np.concatenate(rhs)
    x, *_ = np.linalg.lstsq(M, b, rcond=None)
    dof = max(1, len(b) - 4)
    sigma2 = float(np.sum((M @ x - b) ** 2)) / dof
    cov = sigma2 * np.linalg.pinv(M.T @ M)
    return float(x[3]), float(np.sqrt(max(cov[3, 3], 0.0))), float(np.sqrt(np.mean((M @ x - b) ** 2)))


def board_scale(flange2base: list[pin.SE3], target2cam: list[pin.SE3]) -> tuple[float, float] | None:
    """The scale (and its standard error) by which the camera translations are off the robot's, or None.

    None when the scale is within :data:`MAX_SCALE_ERROR` (or :data:`SCALE_SIGMAS` standard errors)
    of 1, or when one scale does not explain the motions (something else is wrong with them).
    """
    R = _calibrate(flange2base, target2cam, "park").rotation
    scale, sigma, residual = motion_scale(flange2base, target2cam, R)
    if abs(scale - 1.0) <= max(MAX_SCALE_ERROR, SCALE_SIGMAS * sigma):
        return None
    if not (0.5 < scale < 2.0) or residual > SCALE_FIT_RESIDUAL:
        return None
    return scale, sigma


def scale_message(scale: tuple[float, float], square: float | None) -> str:
    """What a board scale the robot motions imply means, naming the implied square size (``square``, m)."""
    s, sigma = scale
    size = f" (squares of {square * s * 1e3:.1f} mm, not {square * 1e3:.1f} mm)" if square else ""
    return (f"the robot motions imply a board {s:.3f} +- {sigma:.3f} times the declared size{size}: check "
            "--square-mm and the camera intrinsics; the translation of cam2flange scales with the board")


def _calibrate(flange2base: list[pin.SE3], target2cam: list[pin.SE3], method: str) -> pin.SE3:
    R, t = cv2.calibrateHandEye(
        R_gripper2base=[F.rotation for F in flange2base], t_gripper2base=[F.translation for F in flange2base],
        R_target2cam=[T.rotation for T in target2cam], t_target2cam=[T.translation for T in target2cam],
        method=METHODS[method])
    if not (np.all(np.isfinite(R)) and np.all(np.isfinite(t))):
        raise CalibrationError(f"hand-eye ({method}) gave no finite solution: the motion set is degenerate")
    U, _, Vt = np.linalg.svd(R)
    return pin.SE3(U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt, np.asarray(t, dtype=float).reshape(3))


def mean_pose(poses: list[pin.SE3]) -> pin.SE3:
    """Chordal mean of poses: mean translation, mean rotation projected onto SO(3)."""
    U, _, Vt = np.linalg.svd(sum(P.rotation for P in poses))
    R = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
    return pin.SE3(R, np.mean([P.translation for P in poses], axis=0))


def target2base_spread(flange2base: list[pin.SE3], target2cam: list[pin.SE3],
                       cam2flange: pin.SE3) -> tuple[pin.SE3, np.ndarray]:
    """Mean ``target2base`` and each view's (rotation rad, translation m) from it, shape (N, 2)."""
    boards = [F * cam2flange * T for F, T in zip(flange2base, target2cam)]
    mean = mean_pose(boards)
    dev = np.array([pose_error(mean, b)[::-1] for b in boards])
    return mean, dev


def solve_hand_eye(names: list[str], flange2base: list[pin.SE3], target2cam: list[pin.SE3],
                   method: str = "park", square: float | None = None) -> HandEyeResult:
    """``cam2flange`` from views ``names`` with ``flange2base`` and ``target2cam`` (one each per view).

    ``square`` (m), when given, only names the implied square size in a scale warning.

    Raises
    ------
    CalibrationError
        Inconsistent counts, too few views, a degenerate motion set, poses that look inverted,
        views that do not agree, or methods that disagree; the message names the problem (and the
        implied square size when a board scale is off).
    """
    if method not in METHODS:
        raise CalibrationError(f"unknown hand-eye method '{method}' (one of {', '.join(METHODS)})")
    if not (len(names) == len(flange2base) == len(target2cam)):
        raise CalibrationError(f"inconsistent views: {len(names)} names, {len(flange2base)} robot poses, "
                               f"{len(target2cam)} board poses")
    check_motion_set(flange2base)
    scale = board_scale(flange2base, target2cam)
    keep, rejected, doubt = reject_outliers(names, flange2base, target2cam, 1.0 if scale is None else scale[0])
    doubts = [] if doubt is None else [doubt]
    F = [flange2base[i] for i in keep]
    T = [target2cam[i] for i in keep]
    check_motion_set(F)
    if rejected:  # the scale of the views kept
        scale = board_scale(F, T)
    if scale is not None:
        doubts.append(scale_message(scale, square))
    X = _calibrate(F, T, method)
    board, dev = target2base_spread(F, T, X)
    scatter_r = float(np.sqrt(np.mean(dev[:, 0] ** 2)))
    scatter_t = float(np.sqrt(np.mean(dev[:, 1] ** 2)))
    scatter = _level(scatter_r, scatter_t, SCATTER)
    if scatter or np.linalg.norm(X.translation) > MAX_CAMERA_OFFSET:
        inverted = [P.inverse() for P in F]
        Xi = _calibrate(inverted, T, method)
        _, dev_i = target2base_spread(inverted, T, Xi)
        if _level(np.sqrt(np.mean(dev_i[:, 0] ** 2)), np.sqrt(np.mean(dev_i[:, 1] ** 2)), SCATTER) == 0:
            raise CalibrationError("the robot poses look inverted (base2flange given where flange2base is "
                                   "expected): their inverses fit the board views, the poses as given do not")
    figures = (f"target2base scatter {np.rad2deg(scatter_r):.2f} deg, {scatter_t * 1e3:.1f} mm (cam2flange "
               f"{np.linalg.norm(X.translation) * 1e3:.0f} mm from the flange)")
    if scatter == 2 or np.linalg.norm(X.translation) > MAX_CAMERA_OFFSET:
        cause = "" if scale is None else f"; {scale_message(scale, square)}"
        raise CalibrationError(f"the views do not agree on one board pose: {figures}{cause}")
    if scatter == 1:
        doubts.append(f"the views agree on one board pose only to {figures}")
    cross = _calibrate(F, T, CROSS_CHECK if method != CROSS_CHECK else "park")
    dt, dr = pose_error(X, cross)
    disagreement = _level(dr, dt, DISAGREEMENT)
    figures = f"{method} and the cross check disagree by {np.rad2deg(dr):.2f} deg, {dt * 1e3:.1f} mm"
    if disagreement == 2:
        raise CalibrationError(f"{figures}: the motion set is too noisy or nearly degenerate")
    if disagreement == 1:
        doubts.append(f"{figures}: a noisy or weakly spread motion set")
    residuals = {names[i]: (float(dev[k, 0]), float(dev[k, 1])) for k, i in enumerate(keep)}
    return HandEyeResult(X, method, cross, board, residuals, rejected, warnings=doubts)
