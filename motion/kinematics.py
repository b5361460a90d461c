"""Forward and inverse kinematics of a UR arm, as a Pinocchio model built from DH parameters.

The model has six revolute joints about their local z axes. Joint i sits at
``L_{i-1} · Rz(theta_i)`` of its parent, where ``L_i = Tz(d_i) · Tx(a_i) · Rx(alpha_i)`` is the link
placement after joint i (``L_0`` is the identity). Frames: ``base`` (the arm base, the universe),
``flange`` (tool0, ``L_6`` after joint 6) and ``tcp`` (``flange * tcp2flange``). Nominal and
factory-calibrated DH go through the same builder.

Inverse kinematics is a closed-loop Levenberg-Marquardt (damped least squares) iteration on the
frame's SE3 error ``log6(frame2base^-1 · target2base)``, seeded from the given joints and clamped
to the joint limits; every returned solution is verified by forward kinematics.
"""

from __future__ import annotations

import threading

import numpy as np
import pinocchio as pin

from cell.errors import Unreachable
from motion.pose import pose_error
from motion.ur_models import DH, JOINT_LOWER, JOINT_UPPER, nominal_dh

FRAMES = ("base", "flange", "tcp")

_MAX_ITERATIONS = 80
_MAX_STEP = 0.5  # rad, largest joint change of one iteration
_DAMPING_FLOOR = 1e-9  # LM damping when the error is small (Sugihara 2011: E + w_bar)
_RESTART_NOISE = (0.3, 0.6, 1.0, 1.6)  # rad, uniform perturbations of the seed for the restarts


def _rot_x(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def link_placement(d: float, a: float, alpha: float) -> pin.SE3:
    """``Tz(d) · Tx(a) · Rx(alpha)``: the placement after a DH joint (lengths m, angle rad)."""
    return pin.SE3(_rot_x(alpha), np.array([a, 0.0, d]))


def build_model(dh: DH, tcp2flange: pin.SE3, lower: np.ndarray, upper: np.ndarray) -> pin.Model:
    """A Pinocchio model of the arm described by ``dh`` with frames ``base``, ``flange`` and ``tcp``.

    ``lower``/``upper`` (6,) are the joint limits in rad.
    """
    model = pin.Model()
    model.name = "ur"
    parent = 0
    after = pin.SE3.Identity()
    for i in range(6):
        placement = after * pin.SE3(_rot_z(dh.theta[i]), np.zeros(3))
        parent = model.addJoint(parent, pin.JointModelRZ(), placement, f"joint{i + 1}",
                                np.array([1e3]), np.array([np.pi]),
                                np.array([lower[i]]), np.array([upper[i]]))
        model.addJointFrame(parent)
        after = link_placement(dh.d[i], dh.a[i], dh.alpha[i])
    last = model.getFrameId("joint6")
    model.addFrame(pin.Frame("base", 0, 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    flange = model.addFrame(pin.Frame("flange", parent, last, after, pin.FrameType.OP_FRAME))
    model.addFrame(pin.Frame("tcp", parent, flange, after * tcp2flange, pin.FrameType.OP_FRAME))
    return model


class Kinematics:
    """Kinematics of one arm: its DH, its TCP and its joint limits.

    Parameters
    ----------
    dh : DH
        Nominal or calibrated DH parameters.
    tcp2flange : pin.SE3, optional
        Pose of the TCP in the flange frame (identity when None).
    lower, upper : ndarray, shape (6,), optional
        Joint limits, rad (default +-2 pi). Must be finite.
    """

    def __init__(self, dh: DH, tcp2flange: pin.SE3 | None = None,
                 lower: np.ndarray | None = None, upper: np.ndarray | None = None) -> None:
        self.dh = dh
        self.tcp2flange = pin.SE3.Identity() if tcp2flange is None else pin.SE3(tcp2flange)
        self.lower = np.full(6, -2.0 * np.pi) if lower is None else np.asarray(lower, dtype=float).reshape(6).copy()
        self.upper = np.full(6, 2.0 * np.pi) if upper is None else np.asarray(upper, dtype=float).reshape(6).copy()
        if not (np.all(np.isfinite(self.lower)) and np.all(np.isfinite(self.upper))):
            raise ValueError("joint limits must be finite")
        if np.any(self.lower >= self.upper):
            raise ValueError(f"joint limits must satisfy lower < upper, got {self.lower} / {self.upper}")
        self.model = build_model(dh, self.tcp2flange, self.lower, self.upper)
        self.data = self.model.createData()
        self._frame_ids = {name: self.model.getFrameId(name) for name in FRAMES}
        self._lock = threading.Lock()  # self.data is shared scratch space

    @classmethod
    def nominal(cls, model: str = "UR5e", tcp2flange: pin.SE3 | None = None) -> "Kinematics":
        """Kinematics of a UR ``model`` with its nominal DH and joint limits."""
        return cls(nominal_dh(model), tcp2flange, JOINT_LOWER[model], JOINT_UPPER[model])

    def with_tcp(self, tcp2flange: pin.SE3) -> "Kinematics":
        """The same arm with another TCP."""
        return Kinematics(self.dh, tcp2flange, self.lower, self.upper)

    # -- forward kinematics ---------------------------------------------------------------------

    def frame2base(self, q: np.ndarray, frame: str = "tcp") -> pin.SE3:
        """Pose of ``frame`` ('base', 'flange', 'tcp') in the base frame at joints ``q`` (6,) rad."""
        fid = self._frame_id(frame)
        qv = self._joints(q)
        with self._lock:
            pin.forwardKinematics(self.model, self.data, qv)
            return pin.SE3(pin.updateFramePlacement(self.model, self.data, fid))

    def flange2base(self, q: np.ndarray) -> pin.SE3:
        """``flange2base`` at joints ``q`` (6,) rad."""
        return self.frame2base(q, "flange")

    def tcp2base(self, q: np.ndarray) -> pin.SE3:
        """``tcp2base`` at joints ``q`` (6,) rad."""
        return self.frame2base(q, "tcp")

    def origins(self, q: np.ndarray) -> np.ndarray:
        """Origins in the base frame at joints ``q`` (6,) rad of the six joint frames, then the flange
        and the TCP, from one forward kinematics; shape (8, 3), m.

        Each joint frame's origin lies on its joint's axis (DH frames): row 2 is the elbow, 4 the
        wrist's second joint.
        """
        qv = self._joints(q)
        with self._lock:
            pin.forwardKinematics(self.model, self.data, qv)
            joints = [self.data.oMi[i].translation for i in range(1, 7)]
            frames = [pin.updateFramePlacement(self.model, self.data, self._frame_ids[f]).translation
                      for f in ("flange", "tcp")]
            return np.array(joints + frames)

    def within_limits(self, q: np.ndarray) -> bool:
        """Whether every joint of ``q`` (6,) rad lies within the limits."""
        qv = np.asarray(q, dtype=float).reshape(-1)
        return qv.size == 6 and bool(np.all(np.isfinite(qv)) and np.all(qv >= self.lower)
                                     and np.all(qv <= self.upper))

    # -- inverse kinematics ---------------------------------------------------------------------

    def ik(self, target2base: pin.SE3, seed: np.ndarray, frame: str = "tcp",
           tol_m: float = 1e-6, tol_rad: float = 1e-5) -> np.ndarray:
        """Joints (6,) rad that put ``frame`` at ``target2base``, near ``seed`` (6,) rad.

        The iteration starts at ``seed``; when it does not converge it restarts from a few
        deterministic perturbations of the seed and keeps the converged solution nearest the seed
        (which may then lie on another branch: compare it with the seed before moving). Every
        joint is finally shifted by whole turns to the equivalent angle nearest the seed that the
        limits allow.

        Raises
        ------
        Unreachable
            No configuration within the limits reaches the pose within ``tol_m`` m / ``tol_rad`` rad.
        """
        fid = self._frame_id(frame)
        q_seed = self._joints(seed)
        target = pin.SE3(target2base)
        start = np.clip(q_seed, self.lower, self.upper)
        rng = np.random.default_rng(0)  # deterministic restarts: the same call gives the same answer
        best_residual = (np.inf, np.inf)
        solutions = []
        with self._lock:
            for noise in (0.0, *_RESTART_NOISE):
                q0 = start if noise == 0.0 else np.clip(start + rng.uniform(-noise, noise, 6), self.lower, self.upper)
                q, residual = self._solve(fid, target, q0, tol_m, tol_rad)
                if q is not None:
                    solutions.append(self._nearest_turn(q, q_seed))
                    if noise == 0.0:
                        break
                elif residual[0] + residual[1] < best_residual[0] + best_residual[1]:
                    best_residual = residual
        if not solutions:
            p = target.translation
            raise Unreachable(
                f"IK: no joint solution within the limits puts the {frame} at "
                f"[{p[0]:.4f}, {p[1]:.4f}, {p[2]:.4f}] m (best residual {best_residual[0] * 1e3:.2f} mm, "
                f"{np.rad2deg(best_residual[1]):.3f} deg after {1 + len(_RESTART_NOISE)} attempts)")
        return min(solutions, key=lambda s: float(np.linalg.norm(s - q_seed)))

    def _solve(self, fid: int, target: pin.SE3, q: np.ndarray, tol_m: float,
               tol_rad: float) -> tuple[np.ndarray | None, tuple[float, float]]:
        """One LM run from ``q``; the solution (or None) and the last (m, rad) residual. Holds the lock."""
        model, data = self.model, self.data
        q = q.copy()
        residual = (np.inf, np.inf)
        for _ in range(_MAX_ITERATIONS):
            pin.forwardKinematics(model, data, q)
            current = pin.updateFramePlacement(model, data, fid)
            residual = pose_error(current, target)
            if residual[0] <= tol_m and residual[1] <= tol_rad:
                return q, residual
            delta = current.actInv(target)  # target in the current frame
            err = pin.log6(delta).vector
            J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL)
            Je = pin.Jlog6(delta.inverse()) @ J  # d err / dq up to sign
            damping = 0.5 * float(err @ err) + _DAMPING_FLOOR
            dq = np.linalg.solve(Je.T @ Je + damping * np.eye(6), Je.T @ err)
            largest = float(np.max(np.abs(dq)))
            if largest > _MAX_STEP:
                dq *= _MAX_STEP / largest
            q_next = np.clip(q + dq, self.lower, self.upper)
            if float(np.max(np.abs(q_next - q))) < 1e-12:
                break  # stuck on a limit or at a singular minimum
            q = q_next
        return None, residual

    def _nearest_turn(self, q: np.ndarray, seed: np.ndarray) -> np.ndarray:
        """``q`` with each joint shifted by whole turns to the value nearest ``seed`` within the limits."""
        out = q.copy()
        for j in range(6):
            k = np.round((seed[j] - q[j]) / (2.0 * np.pi))
            for shift in (k, k - 1, k + 1):
                v = q[j] + 2.0 * np.pi * shift
                if self.lower[j] <= v <= self.upper[j] and abs(v - seed[j]) < abs(out[j] - seed[j]):
                    out[j] = v
        return out

    def _frame_id(self, frame: str) -> int:
        try:
            return self._frame_ids[frame]
        except KeyError:
            raise ValueError(f"unknown frame {frame!r}; expected one of {FRAMES}") from None

    @staticmethod
    def _joints(q: np.ndarray) -> np.ndarray:
        qv = np.asarray(q, dtype=float).reshape(-1)
        if qv.size != 6 or not np.all(np.isfinite(qv)):
            raise ValueError(f"joint vector must hold 6 finite values in rad, got {q!r}")
        return qv.copy()
