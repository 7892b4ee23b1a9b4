"""2D-equal-step path generation (paper section 5, eq. 19-21), for a population of swarms.

For each UAV the segment OT is cut into m+1 equal steps d = |OT| / (m+1). Waypoint P_k lies on
the line L_k perpendicular to OT at the k-th station, so in the rotated frame of eq. 20
(origin O, x' along OT) it is (x'_k, y'_k) with x'_k = k d fixed. Only the lateral offsets
y'_k are optimised: the path is

    Path = O -> P_1 -> ... -> P_m -> T                                    (eq. 19)

    [x'_k]   [ cos θ  sin θ] [x_k - x_O]
    [y'_k] = [-sin θ  cos θ] [y_k - y_O],    θ = atan2(y_T - y_O, x_T - x_O)   (eq. 20, 21)

(eq. 21 writes arctan of the ratio; atan2 keeps the quadrant). Inverted:
P_k = O + x'_k (cos θ, sin θ) + y'_k (-sin θ, cos θ).

DESIGN.md decision 8: when d < S_min for a UAV, it uses fewer waypoints m_v = floor(|OT|/S_min) - 1
(at least 0). Its unused waypoints sit on T with offset 0 and are masked out of the cost.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.floating]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class EqualStepFrame:
    """The rotated frames of one RHC cycle: one per UAV, from its O to its T."""

    origin: FloatArray  # (N, 2) km
    target: FloatArray  # (N, 2) km
    cos: FloatArray  # (N,)
    sin: FloatArray  # (N,)
    along: FloatArray  # (N, m) x'_k, km
    active: BoolArray  # (N, m) waypoint k is used by UAV v (decision 8)

    @property
    def n_uavs(self) -> int:
        return int(self.origin.shape[0])

    @property
    def m(self) -> int:
        return int(self.along.shape[1])

    @cached_property
    def all_active(self) -> bool:
        return bool(self.active.all())

    @property
    def waypoints_used(self) -> NDArray[np.int64]:
        return self.active.sum(axis=1)

    @property
    def stations(self) -> tuple[FloatArray, FloatArray]:
        """O + x'_k (cos θ, sin θ): where each line L_k crosses OT, x and y of shape (N, m)."""
        return (
            self.origin[:, 0:1] + self.along * self.cos[:, None],
            self.origin[:, 1:2] + self.along * self.sin[:, None],
        )

    @classmethod
    def build(
        cls, origin: FloatArray, target: FloatArray, m: int, min_segment_km: float
    ) -> EqualStepFrame:
        origin = np.asarray(origin, dtype=float).reshape(-1, 2)
        target = np.asarray(target, dtype=float).reshape(-1, 2)
        delta = target - origin
        dist = np.hypot(delta[:, 0], delta[:, 1])
        theta = np.arctan2(delta[:, 1], delta[:, 0])  # eq. 21
        if min_segment_km > 0:
            m_v = np.clip(np.floor(dist / min_segment_km).astype(int) - 1, 0, m)
        else:
            m_v = np.full(dist.shape, m)
        k = np.arange(1, m + 1)
        active = k[None, :] <= m_v[:, None]
        step = dist / (m_v + 1)
        along = np.where(active, k[None, :] * step[:, None], dist[:, None])
        return cls(origin, target, np.cos(theta), np.sin(theta), along, active)

    def decode(self, offsets: FloatArray) -> FloatArray:
        """Offsets (..., N, m) -> path points (..., N, m + 2, 2): O, P_1..P_m, T."""
        offsets = np.asarray(offsets, dtype=float)
        lead = offsets.shape[:-2]
        y = offsets.reshape(-1, self.n_uavs, self.m).transpose(2, 1, 0)  # (m, N, n)
        points = self.decode_columns(np.ascontiguousarray(y)).transpose(3, 2, 1, 0)  # (n,N,Q,2)
        return points.reshape(*lead, self.n_uavs, self.m + 2, 2)

    def decode_columns(
        self,
        y: FloatArray,
        basis: tuple[FloatArray, FloatArray, FloatArray] | None = None,
        out: FloatArray | None = None,
    ) -> FloatArray:
        """Hot-path decode: offsets (m, N, n) -> path points (2, m + 2, N, n), x then y.

        The population is the last, contiguous axis so that every later operation runs over
        whole rows of candidates. ``basis`` may pass (stations, unit normals (-sin θ, cos θ),
        active) already broadcast to (2, m, N, n) / (m, N, n) in y's precision. ``out`` may
        pass the result's buffer with rows O and T already written; only P_1..P_m are.
        """
        if basis is None:
            sx, sy = self.stations
            stations = np.stack([sx.T, sy.T])[..., None]
            normal = np.stack([-self.sin, self.cos])[:, None, :, None]
            active: np.ndarray = self.active.T[:, :, None]
        else:
            stations, normal, active = basis
        if not self.all_active:
            y = y * active
        if out is None:
            out = np.empty((2, self.m + 2, self.n_uavs, y.shape[-1]), dtype=y.dtype)
            out[:, 0] = self.origin.T[:, :, None]
            out[:, -1] = self.target.T[:, :, None]
        np.multiply(y, normal, out=out[:, 1:-1])
        out[:, 1:-1] += stations
        return out

    def encode(self, waypoints: FloatArray) -> FloatArray:
        """Waypoints (..., N, m, 2), local frame -> lateral offsets y'_k (..., N, m): eq. 20."""
        dx = waypoints[..., 0] - self.origin[:, 0:1]
        dy = waypoints[..., 1] - self.origin[:, 1:2]
        return np.where(self.active, -self.sin[:, None] * dx + self.cos[:, None] * dy, 0.0)

    def project_path(self, uav: int, path: FloatArray) -> FloatArray:
        """Lateral offsets at this frame's stations of an earlier path (P, 2) of one UAV.

        Used to warm-start a cycle with the previous cycle's plan (DESIGN.md decision 11): the
        old polyline is rotated into the new frame and sampled at the new stations x'_k.
        """
        dx = path[:, 0] - self.origin[uav, 0]
        dy = path[:, 1] - self.origin[uav, 1]
        c, s = self.cos[uav], self.sin[uav]
        x_rot = c * dx + s * dy
        y_rot = -s * dx + c * dy
        order = np.argsort(x_rot, kind="stable")
        lateral = np.interp(self.along[uav], x_rot[order], y_rot[order])
        return np.where(self.active[uav], lateral, 0.0)
