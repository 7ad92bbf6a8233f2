"""Paths: velocity is the derivative of position away from corners; placement; bad input."""

import numpy as np
import pytest

from toknet_bench import CallablePath, Circle, Polyline, Square, ToknetError, make_path

START = np.array([0.3, -0.1, 0.4])
PATHS = {
    "circle-xy": Circle(START, 0.05, 10.0, "xy"),
    "circle-yz": Circle(START, 0.05, 10.0, "yz"),
    "square": Square(START, 0.08, 12.0, "xz"),
    "polyline": Polyline([START, START + [0.1, 0, 0], START + [0.1, 0.05, 0.02]], 5.0),
    "custom": CallablePath(
        lambda s: START + [0.01 * s**2, 0, 0], lambda s: np.array([0.02 * s, 0, 0]), 3.0
    ),
}


@pytest.mark.parametrize("name", PATHS)
def test_velocity_is_derivative_of_position(name):
    path = PATHS[name]
    h = 1e-6
    corners = path.corners()
    for s in np.linspace(0.01, path.S - 0.01, 57):
        if corners.size and np.min(np.abs(corners - s)) < 1e-3:
            continue
        fd = (path.position(s + h) - path.position(s - h)) / (2 * h)
        np.testing.assert_allclose(path.velocity(s), fd, atol=1e-7)


@pytest.mark.parametrize("name", PATHS)
def test_vectorized_matches_scalar(name):
    path = PATHS[name]
    s = np.linspace(0, path.S, 13)
    np.testing.assert_allclose(path.position(s), np.array([path.position(x) for x in s]))
    np.testing.assert_allclose(path.velocity(s), np.array([path.velocity(x) for x in s]))


def test_closed_paths_start_and_end_at_start():
    for path in (PATHS["circle-xy"], PATHS["square"]):
        np.testing.assert_allclose(path.position(0.0), START, atol=1e-15)
        np.testing.assert_allclose(path.position(path.S), START, atol=1e-15)
        np.testing.assert_array_equal(path.velocity(path.S), 0.0)


def test_square_velocity_jumps_at_corners():
    sq = PATHS["square"]
    np.testing.assert_allclose(sq.corners(), [3.0, 6.0, 9.0])
    before, after = sq.velocity(3.0 - 1e-9), sq.velocity(3.0 + 1e-9)
    assert np.linalg.norm(before - after) > 0.9 * np.linalg.norm(before) * np.sqrt(2)
    np.testing.assert_allclose(np.linalg.norm(sq.velocity(1.0)), 4 * 0.08 / 12.0)
    np.testing.assert_allclose(sq.length, 0.32)


def test_circle_length_and_speed():
    c = PATHS["circle-xy"]
    np.testing.assert_allclose(c.length, 2 * np.pi * 0.05, rtol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(c.velocity(2.0)), 2 * np.pi * 0.05 / 10.0)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"kind": "circle", "size": -1.0}, "radius"),
        ({"kind": "square", "size": 0.1, "S": float("nan")}, "S must"),
        ({"kind": "circle", "size": 0.1, "plane": "xx"}, "plane"),
        ({"kind": "spiral", "size": 0.1}, "unknown path kind 'spiral'"),
        ({"kind": "polyline", "size": 0.1}, "waypoints"),
    ],
)
def test_bad_path_input(kwargs, match):
    args = {"start": START, "S": 10.0, **kwargs}
    with pytest.raises(ToknetError, match=match):
        make_path(args.pop("kind"), args.pop("start"), args.pop("size"), args.pop("S"), **args)
