"""The cell's workspace limits: a box in the base frame the arm's elbow, wrist, flange and TCP stay in.

The limits of a cell (the floor, the mobile base's deck, a wall, the packaging machine) are given
as the box a UR controller's safety planes would draw. Every planned motion is checked against it
before it is sent, sample by sample along the path; a path that leaves it is refused with the
point that would leave and by how much.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from motion.kinematics import Kinematics

CHECKED = (("elbow", 2), ("wrist", 4), ("flange", 6), ("TCP", 7))  # rows of Kinematics.origins checked


@dataclass(frozen=True)
class Workspace:
    """An axis-aligned box in the base frame, m: ``lower`` (3,) and ``upper`` (3,)."""

    lower: np.ndarray
    upper: np.ndarray

    def __post_init__(self) -> None:
        lo, hi = np.asarray(self.lower, dtype=float).reshape(3), np.asarray(self.upper, dtype=float).reshape(3)
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo < hi)):
            raise ValueError(f"workspace lower {lo} must lie below upper {hi} on every axis")
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)

    def outside(self, point: np.ndarray) -> str | None:
        """How ``point`` (3,) m leaves the box (e.g. ``z -0.412 m below -0.300 m``), or None inside."""
        for k, axis in enumerate("xyz"):
            if point[k] < self.lower[k]:
                return f"{axis} {point[k]:+.3f} m below {self.lower[k]:+.3f} m"
            if point[k] > self.upper[k]:
                return f"{axis} {point[k]:+.3f} m above {self.upper[k]:+.3f} m"
        return None

    def path_violation(self, kinematics: Kinematics, joints: np.ndarray) -> str | None:
        """Why the sampled path ``joints`` (n, 6) rad leaves the box, or None when it stays inside."""
        joints = np.atleast_2d(np.asarray(joints, dtype=float))
        for k, q in enumerate(joints):
            origins = kinematics.origins(q)
            for name, row in CHECKED:
                why = self.outside(origins[row])
                if why is not None:
                    where = f" at {100.0 * k / (len(joints) - 1):.0f}% of the move" if len(joints) > 1 else ""
                    return f"the {name} would leave the cell's workspace ({why}){where}"
        return None
