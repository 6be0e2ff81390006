"""SO(3) helpers of the reference generators: rotation-vector Jacobians and their rates.

With ``R = exp3(phi) R0`` the world angular velocity is ``J_l(phi) phi_dot``; with
``R = R0 exp3(phi)`` the body angular velocity is ``J_r(phi) phi_dot``. The angular
acceleration adds the *Jacobian rate* ``(d/dt J(phi(t))) phi_dot``, computed here by a central
difference. Conventions: see :mod:`cartesio_cli.interface.trajectory`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import numpy.typing as npt
import pinocchio as pin

Vector = npt.NDArray[np.float64]

RATE_STEP = 1e-5  # rotation-vector step [rad] of the Jacobian-rate central difference
STILL_RATE = 1e-12  # rotation-vector rate [rad/s] below which the Jacobian rate is zero
_SMALL_ANGLE = 1e-4  # [rad] below it the batched Jacobian uses its Taylor expansion


def left_jacobian(phi: Vector) -> Vector:
    """SO(3) left Jacobian: ``d/dt exp3(phi) = [J_l(phi) phi_dot]_x exp3(phi)``."""
    return np.asarray(pin.Jexp3(-phi))


def left_jacobians(phi: Vector) -> Vector:
    """:func:`left_jacobian` of every row of ``phi`` (n × 3 → n × 3 × 3)."""
    theta2 = np.einsum("ni,ni->n", phi, phi)
    theta = np.sqrt(theta2)
    small = theta < _SMALL_ANGLE
    safe = np.where(small, 1.0, theta)
    # J_l = I + (1 − cos θ)/θ² [φ]x + (θ − sin θ)/θ³ [φ]x², with Taylor terms near 0
    a = np.where(small, 0.5 - theta2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    b = np.where(small, 1.0 / 6.0 - theta2 / 120.0, (safe - np.sin(safe)) / safe**3)
    skew = np.zeros((phi.shape[0], 3, 3))
    skew[:, 0, 1], skew[:, 0, 2], skew[:, 1, 2] = -phi[:, 2], phi[:, 1], -phi[:, 0]
    skew[:, 1, 0], skew[:, 2, 0], skew[:, 2, 1] = phi[:, 2], -phi[:, 1], phi[:, 0]
    return np.eye(3) + a[:, None, None] * skew + b[:, None, None] * (skew @ skew)


def right_jacobian(phi: Vector) -> Vector:
    """SO(3) right Jacobian: ``d/dt exp3(phi) = exp3(phi) [J_r(phi) phi_dot]_x``."""
    return np.asarray(pin.Jexp3(phi))


def jacobian_rate(jacobian: Callable[[Vector], Vector], phi: Vector, phi_dot: Vector) -> Vector:
    """``(d/dt jacobian(phi(t))) @ phi_dot``, by a central difference along ``phi_dot``."""
    speed = float(np.linalg.norm(phi_dot))
    if speed < STILL_RATE:
        return np.zeros(3)
    h = RATE_STEP / speed
    return np.asarray(
        (jacobian(phi + h * phi_dot) - jacobian(phi - h * phi_dot)) @ phi_dot / (2.0 * h)
    )


def left_jacobian_rates(phi: Vector, phi_dot: Vector) -> Vector:
    """``jacobian_rate(left_jacobian, ...)`` of every row of ``phi``, ``phi_dot`` (n × 3)."""
    speed = np.linalg.norm(phi_dot, axis=1, keepdims=True)
    h = RATE_STEP / np.maximum(speed, STILL_RATE)
    forward = left_jacobians(phi + h * phi_dot)
    backward = left_jacobians(phi - h * phi_dot)
    rates = np.einsum("nij,nj->ni", forward - backward, phi_dot) / (2.0 * h)
    rates[speed[:, 0] < STILL_RATE] = 0.0
    return np.asarray(rates)


def orthonormalized(rotation: Vector) -> Vector:
    """The rotation matrix nearest ``rotation`` (removes accumulated rounding)."""
    return np.asarray(pin.Quaternion(rotation).normalized().matrix())
