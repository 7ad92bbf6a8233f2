"""Desired end-effector paths ``r_d(s)``, ``s ∈ [0, S]`` in seconds of nominal time.

``velocity(s) = dr_d/ds`` is the nominal end-effector velocity [m/s]; the controller moves at
``k·ṙ_d`` and the path parameter advances as ``ds/dt = k``. Paths are placed relative to a
start point (the robot's start end-effector position) in a plane given by two axes.
"""

from __future__ import annotations

import bisect
import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence

import numba
import numpy as np

from ..errors import ToknetError

_AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}


def plane_axes(plane: str | Sequence[Sequence[float]]) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal in-plane axes (u, v) from ``"xy"``, ``"yz"``, ``"xz"``… or two 3-vectors."""
    if isinstance(plane, str):
        if (
            len(plane) != 2
            or plane[0] not in _AXES
            or plane[1] not in _AXES
            or plane[0] == plane[1]
        ):
            raise ToknetError(f"plane must be two distinct axes like 'xy' or 'yz', got {plane!r}")
        u, v = np.array(_AXES[plane[0]]), np.array(_AXES[plane[1]])
    else:
        arr = np.asarray(plane, dtype=float)
        if arr.shape != (2, 3) or not np.isfinite(arr).all():
            raise ToknetError(f"plane must be two finite 3-vectors, got shape {arr.shape}")
        u = arr[0] / np.linalg.norm(arr[0])
        v = arr[1] - (arr[1] @ u) * u
        if np.linalg.norm(v) < 1e-12:
            raise ToknetError("plane axes must not be parallel")
        v = v / np.linalg.norm(v)
    return u, v


#: Kinds of :func:`sample_into`'s tables (:attr:`Path.table`).
CIRCLE_TABLE, POLYLINE_TABLE = 0, 1


@numba.njit(cache=True)
def sample_into(kind: int, table: np.ndarray, s: float, out: np.ndarray) -> bool:
    """The scalar sample of a circle or polyline, compiled: r_d(s) [m] into ``out[0]`` and
    ṙ_d(s) [m/s] into ``out[1]`` (``out`` (≥ 2, 3)) for s [s] in [0, S); False, nothing
    written, for any other s (NaN included: the caller takes the clipped array route).

    ``table`` (:attr:`Path.table`): a circle's (S, R, ω, then o, u, v per axis: centre and
    in-plane axes), a polyline's (S, segments N, the N + 1 waypoint parameters, then the
    waypoint and velocity (3 + 3 values) of each segment). The operations are
    :meth:`Path.position`'s and :meth:`Path.velocity`'s scalar ones, in their order, without
    fast-math: the same bits."""
    S = table[0]
    if not 0.0 <= s < S:
        return False
    if kind == CIRCLE_TABLE:
        R, w = table[1], table[2]
        phi = 2 * math.pi * s / S
        c, sn = math.cos(phi), math.sin(phi)
        a, b = -w * sn, w * c
        for j in range(3):
            o, u, v = table[3 + 3 * j], table[4 + 3 * j], table[5 + 3 * j]
            out[0, j] = o + R * (c * u + sn * v)
            out[1, j] = a * u + b * v
        return True
    segments = int(table[1])
    cum = table[2:3 + segments]
    i = min(max(np.searchsorted(cum, s, side="right") - 1, 0), segments - 1)
    d = s - cum[i]
    o = 3 + segments + 6 * i
    for j in range(3):
        out[0, j] = table[o + j] + d * table[o + 3 + j]
        out[1, j] = table[o + 3 + j]
    return True


def _point(name: str, value: object) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (3,) or not np.isfinite(arr).all():
        raise ToknetError(f"{name} must be a finite 3-vector, got {value!r}")
    return arr


def _positive(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value) or value <= 0:
        raise ToknetError(f"{name} must be a finite number > 0, got {value}")
    return value


class Path(ABC):
    """A desired end-effector path with nominal duration ``S`` [s]."""

    #: Nominal duration S [s].
    S: float
    #: Short name for reports.
    kind: str = "path"
    #: ``(kind, table)`` of the compiled scalar sample (:func:`sample_into`), or None: the
    #: paths given by formulas (circle, polyline) have one, a :class:`CallablePath` none.
    table: tuple[int, np.ndarray] | None = None

    @abstractmethod
    def position(self, s: float | np.ndarray) -> np.ndarray:
        """r_d(s) [m]: (3,) for scalar s, (len(s), 3) for an array; s is clipped to [0, S]."""

    @abstractmethod
    def velocity(self, s: float | np.ndarray) -> np.ndarray:
        """ṙ_d(s) = dr_d/ds [m/s], same shapes as :meth:`position`; 0 outside [0, S)."""

    def sample(self, s: float) -> tuple[np.ndarray, np.ndarray]:
        """``(position(s), velocity(s))`` at a scalar s [s] (the control loop's call): by
        :func:`sample_into` where the path has a :attr:`table` and s lies in [0, S) (the
        same bits; two rows of one new array), else by the two methods."""
        if self.table is not None and 0.0 <= s < self.S:  # (tested here too: the loop's
            # last step, s ≥ S, loads no compiled code)
            out = np.empty((2, 3))
            sample_into(self.table[0], self.table[1], s, out)
            return out[0], out[1]
        return self.position(s), self.velocity(s)

    def corners(self) -> np.ndarray:
        """Path parameters [s] where the velocity jumps (empty for smooth paths)."""
        return np.empty(0)

    @property
    def length(self) -> float:
        """Arc length [m] (numerical for general paths)."""
        s = np.linspace(0.0, self.S, 4001)
        return float(np.sum(np.linalg.norm(np.diff(self.position(s), axis=0), axis=1)))


class Circle(Path):
    """A circle of ``radius`` [m] through ``start``, traversed once in ``S`` [s].

    The centre lies at ``start − radius·u``; the motion starts along ``v`` (counter-clockwise
    in the (u, v) plane).
    """

    kind = "circle"

    def __init__(
        self,
        start: Sequence[float],
        radius: float,
        S: float,
        plane: str | Sequence[Sequence[float]] = "xy",
    ) -> None:
        self.start = _point("start", start)
        self.radius = _positive("radius", radius)
        self.S = _positive("S", S)
        self.u, self.v = plane_axes(plane)
        self.center = self.start - self.radius * self.u
        # The scalar paths' coefficients: (centre, u, v) per axis and ω = 2πR/S [m/s].
        self._axes = tuple(zip(self.center.tolist(), self.u.tolist(), self.v.tolist(),
                               strict=True))
        self._omega = 2 * math.pi * self.radius / self.S
        self.table = (CIRCLE_TABLE, np.array([self.S, self.radius, self._omega,
                                              *(x for axis in self._axes for x in axis)]))

    def position(self, s: float | np.ndarray) -> np.ndarray:
        if isinstance(s, float | int):  # scalar path (s ≥ S in the loop, final error)
            # Python floats, in numpy's operation order: the bits of the array expression
            phi = 2 * math.pi * min(max(s, 0.0), self.S) / self.S
            c, sn, R = math.cos(phi), math.sin(phi), self.radius
            return np.array([o + R * (c * u + sn * v) for o, u, v in self._axes])
        phi = 2 * math.pi * np.clip(s, 0.0, self.S) / self.S
        c, sn = np.cos(phi), np.sin(phi)
        return self.center + self.radius * (
            np.multiply.outer(c, self.u) + np.multiply.outer(sn, self.v)
        )

    def velocity(self, s: float | np.ndarray) -> np.ndarray:
        if isinstance(s, float | int):
            if not 0.0 <= s < self.S:
                return np.zeros(3)
            phi = 2 * math.pi * s / self.S
            w = self._omega
            a, c = -w * math.sin(phi), w * math.cos(phi)
            return np.array([a * u + c * v for _, u, v in self._axes])
        s_arr = np.asarray(s, dtype=float)
        phi = 2 * math.pi * np.clip(s_arr, 0.0, self.S) / self.S
        w = 2 * math.pi * self.radius / self.S * ((s_arr >= 0) & (s_arr < self.S))
        return np.multiply.outer(-w * np.sin(phi), self.u) + np.multiply.outer(
            w * np.cos(phi), self.v
        )


class Polyline(Path):
    """Straight segments through ``waypoints`` (absolute [m]) at constant speed, in ``S`` [s]."""

    kind = "polyline"

    def __init__(self, waypoints: Sequence[Sequence[float]], S: float) -> None:
        pts = np.asarray(waypoints, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] < 2:
            raise ToknetError(f"waypoints must be at least two 3-vectors, got shape {pts.shape}")
        if not np.isfinite(pts).all():
            raise ToknetError("waypoints contain NaN or inf")
        seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        if (seg <= 0).any():
            raise ToknetError("waypoints must not repeat consecutively (zero-length segment)")
        self.S = _positive("S", S)
        self.waypoints = pts
        self._cum = np.concatenate([[0.0], np.cumsum(seg)]) / seg.sum() * self.S  # s at waypoints
        self._vel = np.diff(pts, axis=0) / np.diff(self._cum)[:, None]
        self._cum_list = [float(x) for x in self._cum]
        # The scalar paths' segments: (waypoint, velocity) as Python floats per axis.
        self._segs = [tuple(zip(p.tolist(), v.tolist(), strict=True))
                      for p, v in zip(pts[:-1], self._vel, strict=True)]
        self.table = (POLYLINE_TABLE, np.concatenate([
            [self.S, len(self._vel)], self._cum,
            np.hstack([pts[:-1], self._vel]).ravel()]))

    def corners(self) -> np.ndarray:
        return self._cum[1:-1].copy()

    def _segment(self, s: np.ndarray) -> np.ndarray:
        return np.clip(np.searchsorted(self._cum, s, side="right") - 1, 0, len(self._vel) - 1)

    def position(self, s: float | np.ndarray) -> np.ndarray:
        if isinstance(s, float | int):  # scalar path (s ≥ S in the loop, final error)
            sc = min(max(s, 0.0), self.S)
            i = min(max(bisect.bisect_right(self._cum_list, sc) - 1, 0), len(self._vel) - 1)
            d = sc - self._cum_list[i]
            return np.array([p + d * v for p, v in self._segs[i]])
        s = np.clip(np.asarray(s, dtype=float), 0.0, self.S)
        i = self._segment(s)
        return self.waypoints[i] + (s - self._cum[i])[..., None] * self._vel[i]

    def velocity(self, s: float | np.ndarray) -> np.ndarray:
        if isinstance(s, float | int):
            if not 0.0 <= s < self.S:
                return np.zeros(3)
            i = min(max(bisect.bisect_right(self._cum_list, s) - 1, 0), len(self._vel) - 1)
            return self._vel[i].copy()
        s = np.asarray(s, dtype=float)
        inside = ((s >= 0) & (s < self.S))[..., None]
        return self._vel[self._segment(s)] * inside


class Square(Polyline):
    """A square of ``side`` [m] from ``start`` along u, v, −u, −v, in ``S`` [s].

    The velocity jumps at the three inner corners (s = S/4, S/2, 3S/4).
    """

    kind = "square"

    def __init__(
        self,
        start: Sequence[float],
        side: float,
        S: float,
        plane: str | Sequence[Sequence[float]] = "xy",
    ) -> None:
        start = _point("start", start)
        self.side = _positive("side", side)
        u, v = plane_axes(plane)
        L = self.side
        super().__init__([start, start + L * u, start + L * (u + v), start + L * v, start], S)


class CallablePath(Path):
    """A path from user callables ``position(s) -> (3,)`` and ``velocity(s) -> (3,)`` [m, m/s].

    Both are called with scalar ``s``; arrays are handled by looping.
    """

    kind = "custom"

    def __init__(
        self,
        position: Callable[[float], Sequence[float]],
        velocity: Callable[[float], Sequence[float]],
        S: float,
    ) -> None:
        self.S = _positive("S", S)
        self._pos, self._vel = position, velocity

    def _eval(self, fn: Callable[[float], Sequence[float]], s: float | np.ndarray) -> np.ndarray:
        s_arr = np.asarray(s, dtype=float)
        flat = [np.asarray(fn(float(x)), dtype=float) for x in np.atleast_1d(s_arr).ravel()]
        if any(v.shape != (3,) for v in flat):
            raise ToknetError("a custom path's callables must return 3-vectors")
        out = np.array(flat)
        return out[0] if s_arr.ndim == 0 else out.reshape(s_arr.shape + (3,))

    def position(self, s: float | np.ndarray) -> np.ndarray:
        return self._eval(self._pos, np.clip(s, 0.0, self.S))

    def velocity(self, s: float | np.ndarray) -> np.ndarray:
        s_arr = np.asarray(s, dtype=float)
        inside = (s_arr >= 0) & (s_arr < self.S)
        return self._eval(self._vel, np.clip(s_arr, 0.0, self.S)) * inside[..., None]


PATH_KINDS = ("circle", "square", "polyline")


def make_path(
    kind: str,
    start: Sequence[float],
    size: float,
    S: float,
    plane: str | Sequence[Sequence[float]] = "xy",
    waypoints: Sequence[Sequence[float]] | None = None,
) -> Path:
    """A named path placed at ``start``: circle (size = radius), square (size = side) or
    polyline (``waypoints`` are offsets from ``start`` [m]; size ignored)."""
    if kind == "circle":
        return Circle(start, size, S, plane)
    if kind == "square":
        return Square(start, size, S, plane)
    if kind == "polyline":
        if waypoints is None:
            raise ToknetError("a polyline path needs waypoints")
        offsets = np.asarray(waypoints, dtype=float)
        return Polyline(_point("start", start) + offsets, S)
    raise ToknetError(f"unknown path kind {kind!r}; known kinds: {', '.join(PATH_KINDS)}")
