"""The generated robots' kinematic data: the spatial chain ``chain-N`` of any size and the
planar base of ``mobile-panda`` (docs/design.md §4, "Robots of any size").

``chain-N`` (N from :data:`CHAIN_MIN` to :data:`CHAIN_MAX` revolute joints) follows one
modified-DH pattern (rows ``(α_{i−1}, a_{i−1}, d_i, offset)`` as in :mod:`.robots`):

    α₀ = 0,  α_{i−1} = (−1)^i·π/2 (i ≥ 2),  a_{i−1} = 0,  d_i = ℓ,  offset 0,   ℓ = 1/N m,

and its end effector is the point (ℓ, 0, 0) in joint N's frame. Each link is a segment of
length ℓ along its joint's own axis, the next axis at right angles to it, alternately twisted
by ±π/2: a three-dimensional snake whose axes are never all parallel, so J (6 × N, N ≥ 6) has
full row rank away from singular poses. Reach: N segments of ℓ, 1 m from joint 1 (at height ℓ
over the base) whatever N. Velocity limits ±7/N rad/s on every joint
(:func:`chain_velocity_limit`; 1 rad/s for chain-7), no position limits: the joints' limits
add up to the same 7 rad/s at every N, so that the end effector's reachable speeds, and the
time a path takes at k*, stay of one order across N (k* at the start pose of a 0.1 m/s
velocity along x, y or z, the pose task's angular velocity 0: 0.44–13.2 over N = 3…224)
instead of growing with N. Start pose :func:`chain_q0`: q_i = 0.4 rad for odd i,
0.5·sin(2.4·i) rad for even i, a bent pose away from the stretched (singular) one: there the
smallest singular value of the 6-row J is 0.023–0.25 m/rad (N = 6…256; of the 3-row J
0.11–0.31 m/rad, N = 3…256; at N = 3…32, every 16th N to 248, 224 and 256), against
0.11–0.22 m/rad for the bundled 6- and 7-joint arms at their nominal poses; the smallest,
0.023–0.029, at N = 6…10 (checked in tests/test_chains.py).

``mobile-panda``: the Panda (:data:`~.robots.URDF_ROBOTS`) on an omnidirectional planar base,
three one-dof joints in front of its seven: ``base_x``, ``base_y`` (prismatic along the world's
x and y [m]) and ``base_yaw`` (revolute about the world's z [rad]), the arm mounted
:data:`MOBILE_BASE_HEIGHT` above the base's origin. The base's own velocity limits are
:data:`MOBILE_BASE_VELOCITY_LIMIT` (x, y [m/s], yaw [rad/s]; those of a holonomic base such as
Clearpath's Ridgeback, 1.1 m/s and 2 rad/s at most, kept at half: a base carrying an arm moves
slower than its top speed); its position is unlimited.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pinocchio as pin

#: The fewest and most joints of ``chain-N``.
CHAIN_MIN, CHAIN_MAX = 3, 256
#: The sum of a chain's joint velocity limits [rad/s]: each of its N joints gets 1/N of it
#: (:func:`chain_velocity_limit`).
CHAIN_SPEED_BUDGET = 7.0
#: A chain's total length [m]: its reach from joint 1.
CHAIN_LENGTH = 1.0
#: ``chain-<digits>``: a name of the chain family (its N checked by :func:`chain_size`).
CHAIN_NAME = re.compile(r"chain-(\d+)")

#: The planar base's velocity limits: x [m/s], y [m/s], yaw [rad/s].
MOBILE_BASE_VELOCITY_LIMIT = (0.5, 0.5, 1.0)
#: Height [m] of the arm's mount (its ``panda_link0``) over the base's origin.
MOBILE_BASE_HEIGHT = 0.3
#: The base's joints, in the model's (and q's) order.
MOBILE_BASE_JOINTS = ("base_x", "base_y", "base_yaw")


def chain_size(name: str) -> int | None:
    """N of a ``chain-N`` name (None for any other name); raises ValueError for a chain name
    whose N is outside [:data:`CHAIN_MIN`, :data:`CHAIN_MAX`]."""
    match = CHAIN_NAME.fullmatch(name)
    if match is None:
        return None
    n = int(match.group(1))
    if not CHAIN_MIN <= n <= CHAIN_MAX:
        raise ValueError(
            f"robot {name!r}: a chain has {CHAIN_MIN} to {CHAIN_MAX} joints (chain-N with N "
            f"from {CHAIN_MIN} to {CHAIN_MAX}), got N = {n}"
        )
    return n


def chain_dh(n: int) -> tuple[tuple[float, float, float, float], ...]:
    """``chain-n``'s modified-DH table (module docstring): rows (α [rad], a [m], d [m],
    offset [rad])."""
    seg = CHAIN_LENGTH / n
    return tuple((0.0 if i == 1 else (-1) ** i * math.pi / 2, 0.0, seg, 0.0)
                 for i in range(1, n + 1))


def chain_tool(n: int) -> tuple[float, float, float]:
    """``chain-n``'s end effector in joint n's frame [m]: one segment along its x axis."""
    return (CHAIN_LENGTH / n, 0.0, 0.0)


def chain_velocity_limit(n: int) -> float:
    """Each joint's velocity limit of ``chain-n`` [rad/s]: :data:`CHAIN_SPEED_BUDGET` / n."""
    return CHAIN_SPEED_BUDGET / n


def chain_q0(n: int) -> np.ndarray:
    """``chain-n``'s start pose [rad]: 0.4 at odd joints, 0.5·sin(2.4·i) at even joints i."""
    i = np.arange(1, n + 1)
    return np.where(i % 2 == 1, 0.4, 0.5 * np.sin(2.4 * i))


def mobile_base(arm: pin.Model) -> pin.Model:
    """``arm`` mounted on the planar base: the joints of :data:`MOBILE_BASE_JOINTS` (PX, PY,
    RZ, at the world's origin), then ``arm``'s joints, its universe placed
    :data:`MOBILE_BASE_HEIGHT` over the base's origin (frame ``base_link``)."""
    base = pin.Model()
    parent = 0
    for name, joint in zip(MOBILE_BASE_JOINTS,
                           (pin.JointModelPX(), pin.JointModelPY(), pin.JointModelRZ()),
                           strict=True):
        parent = base.addJoint(parent, joint, pin.SE3.Identity(), name)
        base.appendBodyToJoint(parent, pin.Inertia.FromSphere(1.0, 0.05), pin.SE3.Identity())
    frame = base.addFrame(pin.Frame("base_link", parent, 0, pin.SE3.Identity(),
                                    pin.FrameType.OP_FRAME))
    mount = pin.SE3(np.eye(3), np.array([0.0, 0.0, MOBILE_BASE_HEIGHT]))
    return pin.appendModel(base, arm, frame, mount)
