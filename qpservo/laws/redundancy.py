r"""Redundancy of the classic law (Chaumette 2014, eqs. 9-10): pseudo-inverse, projection operators,
joint-limit avoidance (docs/conventions.md, "Control laws").

- Classic projector :math:`P = I - J^+ J` onto the null space of the task Jacobian (Marchand et al. 2005).
- Large projection operator of Marey & Chaumette 2010 (eq. 24), as ViSP ``vpServo::computeProjectionOperators``:
  :math:`P_{\|e\|} = I - \frac{J^\top e e^\top J}{e^\top J J^\top e}`, blended with the classic projector by a
  sigmoid of :math:`\|e\|` between 0.1 and 0.7, so the secondary task keeps acting when the main task
  constrains every degree of freedom.
- Joint-limit avoidance secondary task of Marey & Chaumette 2010b, as ViSP
  ``vpServo::secondaryTaskJointLimitAvoidance``.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from .. import linalg
from .._validation import as_finite, ordered_bounds
from ..errors import InvalidValueError, NonFiniteError

#: |e| below e0: classic projector; above e1: large projector; a sigmoid between (ViSP e0_, e1_).
LARGE_PROJECTOR_SWITCH = (0.1, 0.7)

_EPS = float(np.finfo(float).eps)


def pseudo_inverse(J: np.ndarray, threshold: float = 1e-6) -> tuple[np.ndarray, int, np.ndarray]:
    r"""Moore-Penrose pseudo-inverse with ViSP's rank threshold, from one SVD.

    Singular values not above ``threshold * sigma_max`` are treated as 0 (ViSP
    ``vpMatrix::pseudoInverse(Ap, sv, 1e-6, imA, imAt)``). The SVD is
    :class:`qpservo.linalg.PseudoInverse`'s (one-sided Jacobi for a step's small J, LAPACK for large ones).

    Args:
        J: a finite (k, n) matrix (its shape is not checked here: the callers have).
        threshold: relative singular-value threshold in (0, 1) [-].

    Returns:
        ``(J_pinv (n, k), rank, Vr (n, rank))`` with ``Vr`` an orthonormal basis of the row space of J,
        so that :math:`J^+ J = V_r V_r^\top`.

    Raises:
        NonFiniteError: J holds a NaN or an infinity.
    """
    J = linalg.kernel_array(np.asarray(J, dtype=float))
    solver = linalg.PseudoInverse(*J.shape)
    if solver.solve(J, np.zeros(J.shape[0]), threshold) is None:
        raise NonFiniteError(f"J must be finite, got {J}")
    J_pinv, Vr = solver.pinv()
    return J_pinv, solver.rank, Vr


def classic_projector(Vr: np.ndarray) -> np.ndarray:
    r"""Null-space projector :math:`I - J^+ J = I - V_r V_r^\top` (n, n) from the row-space basis
    ``Vr`` (n, r) of J (see :func:`pseudo_inverse`)."""
    return np.eye(Vr.shape[0]) - Vr @ Vr.T


def large_projector_weight(norm_e: float) -> float:
    r"""ViSP's switching weight :math:`\sigma(\|e\|)` in [0, 1] of the large projection operator.

    .. math:: \sigma = \frac{1}{1 + \exp(-12 \frac{\|e\| - e_0}{e_1 - e_0} + 6)} \text{ on } [e_0, e_1]

    with :math:`\sigma = 0` below :math:`e_0 = 0.1` and 1 above :math:`e_1 = 0.7` (units of e).
    """
    e0, e1 = LARGE_PROJECTOR_SWITCH
    if norm_e > e1:
        return 1.0
    if norm_e >= e0:
        return float(1.0 / (1.0 + np.exp(-12.0 * (norm_e - e0) / (e1 - e0) + 6.0)))
    return 0.0


def large_projector(
    J: np.ndarray, e: np.ndarray, classic: np.ndarray | Callable[[], np.ndarray]
) -> np.ndarray:
    r"""Large projection operator (n, n) of Marey & Chaumette 2010, eq. 24, with ViSP's smooth switching.

    .. math::
        P = \sigma(\|e\|)\, P_{\|e\|} + (1 - \sigma(\|e\|))\, (I - J^+ J)

    with :math:`\sigma` from :func:`large_projector_weight`.

    Args:
        J: task Jacobian (k, n); e: task error (k,).
        classic: the classic projector :math:`I - J^+ J` (n, n), or a function returning it, called
            only when the result needs it (not when :math:`\sigma = 1`).
    """
    e = np.asarray(e, dtype=float)
    sig = large_projector_weight(math.sqrt(float(e @ e)))
    get_classic = classic if callable(classic) else lambda: classic
    if sig == 0.0:
        return get_classic()
    Jte = J.T @ e
    pp = float(Jte @ Jte)
    if pp <= _EPS:  # e in the left null space of J: P_|e| undefined, keep the classic one
        return get_classic()
    P_norm_e = np.eye(J.shape[1]) - np.outer(Jte, Jte) / pp
    if sig == 1.0:
        return P_norm_e
    return sig * P_norm_e + (1.0 - sig) * get_classic()


def joint_limit_avoidance(
    q,
    q_dot,
    q_min,
    q_max,
    P: np.ndarray,
    rho: float = 0.1,
    rho1: float = 0.3,
    lambda_tune: float = 0.7,
) -> np.ndarray:
    r"""Joint-limit avoidance secondary task (n,) [rad/s], already projected by ``P`` (Marey & Chaumette 2010b).

    Each joint range is shrunk by ``rho`` to the activation thresholds :math:`q_{l_0}` and widened back by
    ``rho * rho1`` to the full-activation thresholds :math:`q_{l_1}`. Beyond :math:`q_{l_0}` the joint i
    contributes :math:`-\lambda_l (1 + \lambda_{tune})\, b_i\, P g_i` with :math:`g_i = \pm e_i`,
    :math:`b_i = |\dot q_i| / |(P g_i)_i|` (only when :math:`b_i < 1`) and :math:`\lambda_l` a sigmoid
    reaching 1 at :math:`q_{l_1}`. This is ViSP's ``vpServo::secondaryTaskJointLimitAvoidance`` (3.5)
    except in one case: for a joint i past :math:`q_{l_0}` with :math:`b_i \ge 1`, ViSP does not
    assign its loop variable ``q2_i`` and adds it to the sum again as the preceding joints left it (a
    second copy of the term of the nearest preceding joint that assigned it, or 0 when that joint is
    inside its range or there is none); here joint i contributes 0, as the formula says. E.g. limits :math:`\pm 1`, :math:`q = (0.95, 0.95, 0)`,
    :math:`\dot q = (0.2, 2, 0)`, P = I: here (-0.34, 0, 0), ViSP (-0.68, 0, 0).

    Args:
        q: joint positions (n,) [rad]; q_dot: current joint velocities (n,) [rad/s].
        q_min, q_max: joint limits (n,) [rad] (-inf, +inf for a joint without a range: not avoided).
        P: projector (n, n), usually the large projection operator of the current task.
        rho: in (0, 0.5); rho1: in (0, 1]; lambda_tune: in [0, 1].
    """
    q_min, q_max = ordered_bounds("joint limits", q_min, q_max, unbounded=True)
    n = q_min.shape[0]
    q = as_finite("q", q, shape=(n,))
    q_dot = as_finite("q_dot", q_dot, shape=(n,))
    P = as_finite("P", P, shape=(n, n))
    if not 0.0 < rho < 0.5 or not 0.0 < rho1 <= 1.0 or not 0.0 <= lambda_tune <= 1.0:
        raise InvalidValueError(
            f"need 0 < rho < 0.5, 0 < rho1 <= 1, 0 <= lambda_tune <= 1; got rho={rho}, rho1={rho1}, "
            f"lambda_tune={lambda_tune}"
        )
    limited = np.isfinite(q_min) & np.isfinite(q_max)  # a joint without a finite range is not avoided:
    q_min, q_max = np.where(limited, q_min, q - 1.0), np.where(limited, q_max, q + 1.0)  # (a range around q)
    span = q_max - q_min
    l0_min, l0_max = q_min + rho * span, q_max - rho * span
    l1_min, l1_max = l0_min - rho * rho1 * span, l0_max + rho * rho1 * span
    g = np.where(limited & (q < l0_min), -1.0, np.where(limited & (q > l0_max), 1.0, 0.0))
    Pg_diag = np.abs(np.diag(P))  # |(P g_i)_i| = |P_ii|
    with np.errstate(divide="ignore", invalid="ignore"):
        b = np.where(Pg_diag > 0.0, np.abs(q_dot) / Pg_diag, np.inf)
    sigmoid_max = 1.0 / (1.0 + np.exp(-12.0 * (q - l0_max) / (l1_max - l0_max) + 6.0))
    sigmoid_min = 1.0 / (1.0 + np.exp(-12.0 * (q - l0_min) / (l1_min - l0_min) + 6.0))
    beyond = (q < l1_min) | (q > l1_max)
    lambda_l = np.where(beyond, 1.0, np.where(q >= l0_max, sigmoid_max, sigmoid_min))
    active = (g != 0.0) & (b < 1.0)
    coef = np.where(active, -lambda_l * (1.0 + lambda_tune) * np.where(active, b, 0.0), 0.0)
    return P @ (g * coef)


def check_secondary(secondary, n: int) -> np.ndarray:
    """Validate a secondary-task velocity de2/dt (n,) [rad/s]."""
    return as_finite("secondary task", secondary, shape=(n,))
