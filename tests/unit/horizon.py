"""A hand-built HorizonProblem for the cost tests: UAVs from origins to targets, discs, limits."""

import math

import numpy as np

from planner_service.planning.equal_step import EqualStepFrame
from planner_service.planning.problem import Discs, HorizonProblem, Limits

R_TURN = 0.2 / math.radians(12.0)  # 955 m: 200 m/s at 12 deg/s
LIMITS = Limits(
    max_yaw_rad=math.radians(30),
    min_segment_km=0.5,
    min_separation_km=1.0,
    area_half_width_km=10,
    turn_radius_km=R_TURN,
)


def problem(origins, targets, headings=None, threats=(), threat_vel=None, mask=None, **kw):
    origins, targets = np.asarray(origins, float), np.asarray(targets, float)
    frame = EqualStepFrame.build(origins, targets, kw.pop("m", 4), LIMITS.min_segment_km)
    if headings is None:
        d = targets - origins
        headings = np.arctan2(d[:, 1], d[:, 0])
    threats = np.asarray(threats, float).reshape(-1, 2)
    n, k = len(origins), len(threats)
    discs = Discs(
        pos=threats,
        vel=np.zeros((k, 2)) if threat_vel is None else np.asarray(threat_vel, float),
        missile_km=np.asarray(kw.pop("missile", np.full(k, 2.0)), float),
        keepout_km=np.asarray(kw.pop("keepout", np.zeros(k)), float),
        threat_km=np.asarray(kw.pop("radius", np.full(k, 3.0)), float),
        mask=np.ones((n, k), bool) if mask is None else np.asarray(mask, bool),
    )
    return HorizonProblem(
        frame=frame,
        heading_rad=np.asarray(headings, float),
        discs=discs,
        limits=kw.pop("limits", LIMITS),
        speed_kmps=0.2,
        precision=kw.pop("precision", "float64"),
        **kw,
    )
