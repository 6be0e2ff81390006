"""Hierarchical QP (iHQP): a cascade of QPs, one per priority level.

Level ``i`` solves::

    min_x  ‖A_i x − b_i‖²_W + ε‖x‖²
    s.t.   x_l <= x <= x_u,  h_l <= G x <= h_u,
           A_j x = A_j x*_j  for every higher level j.

The higher-level equalities are eliminated: with ``N`` an orthonormal basis of the null space
of every row fixed so far, level ``i`` optimises ``z`` in ``x = x*_{i-1} + N z``. This is the
same feasible set as stacking every ``A_j x = A_j x*_j``, without redundant or rank-deficient
rows (conflicting and singular levels stay well posed), and each level has fewer unknowns.

Each level is first solved in closed form (a Cholesky solve of ``NᵀPN``); when that optimum
already satisfies the bounds and inequalities it *is* the QP optimum (the problem is convex),
so the QP back-end only runs for levels where a bound is active.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import lapack

from cartesio_cli.solver.backends import Qp, QpBackend, QpResult, make_backend
from cartesio_cli.stack.problem import DEFAULT_DAMPING

# Slack [velocity units, m/s or rad/s] by which a closed-form step may cross a bound or an
# inequality row and still be accepted: rounding of ``x + N z`` only, far below the QP tolerance.
BOUND_TOLERANCE = 1e-12
# Ridge [cost per (unit velocity)²] under a user regulariser ``ε AᵀWA``, whose tasks may leave
# joints unweighted: keeps every level's Hessian positive definite (Cholesky, strictly convex
# QP); 1e6 times below the default ε, so it does not bias the solution.
REGULARIZER_RIDGE = 1e-12


@dataclass
class LevelProblem:
    """The rows of one priority level: minimise ``‖W^½ (A x − b)‖²``."""

    A: np.ndarray
    b: np.ndarray
    w: np.ndarray


@dataclass
class HqpResult:
    """Outcome of one hierarchical solve.

    ``status`` is ``ok``; ``degraded`` when a lower level failed and the solution of the
    levels above it is returned; ``failed`` or ``infeasible`` (the command is zero velocity).
    ``level_status`` says per level how it was solved (``closed-form``, the QP status, ...).
    """

    x: np.ndarray
    status: str = "ok"
    message: str = ""
    level_status: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """Whether every level was solved."""
        return self.status == "ok"


@dataclass(slots=True)
class _Limits:
    """The bounds and inequality rows every level shares (``G`` may have no rows), and the
    same widened by the bound tolerance: what a closed-form step may reach (:meth:`admit`)."""

    x_l: np.ndarray
    x_u: np.ndarray
    G: np.ndarray
    h_l: np.ndarray
    h_u: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    g_lo: np.ndarray | None
    g_hi: np.ndarray | None

    @classmethod
    def of(
        cls,
        x_l: np.ndarray,
        x_u: np.ndarray,
        G: np.ndarray,
        h_l: np.ndarray,
        h_u: np.ndarray,
        tol: float,
    ) -> _Limits:
        """The limits of a solve, with the slack ``tol`` on every side."""
        rows = G.shape[0] > 0
        g_lo, g_hi = (h_l - tol, h_u + tol) if rows else (None, None)
        return cls(x_l, x_u, G, h_l, h_u, x_l - tol, x_u + tol, g_lo, g_hi)

    def admit(self, x: np.ndarray) -> bool:
        """Whether ``x`` satisfies the bounds and inequality rows (within the tolerance)."""
        if np.count_nonzero(x < self.lo) or np.count_nonzero(x > self.hi):
            return False
        if self.g_lo is None or self.g_hi is None:
            return True
        gx = self.G @ x
        return not (np.count_nonzero(gx < self.g_lo) or np.count_nonzero(gx > self.g_hi))


@dataclass(slots=True)
class _Regularization:
    """The cost every level adds, ``½ xᵀPx + cᵀx``: ``P = ε I`` and ``c = 0`` when ``P`` is
    None (no regularisation tasks); ``scaled_identity`` is ``ε I``."""

    eps: float
    scaled_identity: np.ndarray
    P: np.ndarray | None = None
    c: np.ndarray | None = None


class HierarchicalQp:
    """Solves a list of :class:`LevelProblem` by strict priority, reusing solver objects."""

    def __init__(
        self,
        nv: int,
        back_end: str = "piqp",
        regularization: float = 1e-6,
        tolerance: float = 1e-9,
        rank_tolerance: float = 1e-9,
        always_qp: bool = False,
        damping: float = DEFAULT_DAMPING,
    ) -> None:
        self.nv = nv
        self.backend: QpBackend = make_backend(back_end, tolerance)
        # An active-set solver for the degenerate QPs an interior-point method can fail on
        # (bounds pinning a level to a point): a level is retried on it before giving up.
        self.fallback: QpBackend | None = (
            make_backend("daqp", tolerance) if back_end != "daqp" else None
        )
        self.regularization = regularization
        self.damping = damping
        self.rank_tolerance = rank_tolerance
        self.bound_tolerance = BOUND_TOLERANCE
        self.equality_tolerance = 1e-6
        self.always_qp = always_qp
        self._eye = np.eye(nv)
        self._scaled_eye = (regularization, regularization * self._eye)  # (ε, ε I), cached
        self._empty_rows = np.zeros((0, nv))
        self._empty = np.zeros(0)
        self._inf = np.full(nv, np.inf)  # "no bound" on the step of a reduced level
        self._minus_inf = -self._inf
        self._no_freedom = np.zeros((nv, 0))
        # [0; I] (Fortran order) by (size, rank): the columns of Q that span a null space.
        self._tails: dict[tuple[int, int], np.ndarray] = {}

    def solve(
        self,
        levels: list[LevelProblem],
        x_l: np.ndarray,
        x_u: np.ndarray,
        G: np.ndarray | None = None,
        h_l: np.ndarray | None = None,
        h_u: np.ndarray | None = None,
        regularizer: LevelProblem | None = None,
        hard_first_level: bool = False,
        damped: bool = False,
    ) -> HqpResult:
        """Solve the hierarchy; never returns NaN (failure gives a safe command).

        With ``hard_first_level`` the first level holds equality constraints: if the bounds
        leave no way to satisfy them, the result is ``infeasible`` with zero velocity.
        ``damped`` adds :attr:`damping` (an inequality row blocks the motion: a target may be
        out of reach); without it the solve is the exact lexicographic least squares.
        """
        nv = self.nv
        reg = self._regularization_terms(regularizer)
        damping = self.damping if damped else 0.0
        # What every level shares: the regularisation cost and the limits (no equalities,
        # the higher levels are eliminated through the null-space basis).
        limits = _Limits.of(
            x_l,
            x_u,
            self._empty_rows if G is None else G,
            self._empty if h_l is None else h_l,
            self._empty if h_u is None else h_u,
            self.bound_tolerance,
        )
        null: np.ndarray | None = None  # basis of the free directions; None means all of R^nv
        x = np.zeros(nv)
        moved = False  # whether a level has moved x from the origin
        statuses: list[str] = []
        for i, level in enumerate(levels):
            if null is not None and null.shape[1] == 0:
                statuses.append("skipped (no freedom left)")
                continue
            AN, H, g = self._reduced(level, null, x if moved else None, reg, damping)
            z = None if self.always_qp else self._closed_form(H, g)
            x_new = None if z is None else (x + z if null is None else x + null @ z)
            if x_new is not None and limits.admit(x_new):
                statuses.append("closed-form")
            else:
                res = self._qp(i, H, g, null, x, limits)
                statuses.append(res.status)
                if not res.ok:
                    if i == 0:
                        return HqpResult(np.zeros(nv), "failed", f"level 0: {res.status}", statuses)
                    return HqpResult(x, "degraded", f"level {i}: {res.status}", statuses)
                step = res.x if null is None else null @ res.x
                # Interior-point solutions sit within the solver tolerance of active bounds:
                # project so that a bound is never exceeded, even by 1e-9.
                x_new = np.clip(x + step, x_l, x_u)
            x, moved = x_new, True
            if i == 0 and hard_first_level:
                residual = float(np.abs(level.A @ x - level.b)[level.w > 0].max(initial=0.0))
                # Relative to the rows' scale: equations of motion in newtons hold to 1e-6 N
                # only up to the solver's precision on forces of hundreds of newtons.
                scale = max(1.0, float(np.abs(level.b).max(initial=0.0)))
                if residual > self.equality_tolerance * scale:
                    return HqpResult(
                        np.zeros(nv),
                        "infeasible",
                        f"equality constraints violated by {residual:.3g} within the bounds",
                        statuses,
                    )
            if i + 1 < len(levels):
                null = self._shrink_null_space(null, AN, level.w)
        return HqpResult(x, "ok", "", statuses)

    # ------------------------------------------------------------------ pieces
    def _reduced(
        self,
        level: LevelProblem,
        null: np.ndarray | None,
        x: np.ndarray | None,
        reg: _Regularization,
        damping: float = 0.0,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The level in the step ``z`` (``x + N z``): ``AN = A N`` and ``½ zᵀHz + gᵀz``.

        ``H = (AN)ᵀW(AN) + NᵀPN`` and ``g = (AN)ᵀW(A x − b) + Nᵀ(P x + c)``; ``x`` None is the
        origin. With ``P = ε I`` (no regularisation tasks), ``NᵀPN = ε I`` (``N`` has
        orthonormal columns).
        """
        A = level.A
        AN = A if null is None else A @ null
        WAN = AN * level.w[:, None]
        H = AN.T @ WAN
        g = WAN.T @ (-level.b if x is None else A @ x - level.b)
        if damping > 0.0:  # Levenberg–Marquardt: the more is asked, the more speed costs
            mu = damping * float(level.w @ (level.b * level.b))
            H.flat[:: H.shape[0] + 1] += mu
            if x is not None:
                g += mu * (x if null is None else null.T @ x)
        if reg.P is None:
            r = H.shape[0]
            H += reg.scaled_identity[:r, :r]
            if x is not None:
                g += reg.eps * (x if null is None else null.T @ x)
            return AN, H, g
        assert reg.c is not None
        H += reg.P if null is None else null.T @ reg.P @ null
        gradient = reg.c if x is None else reg.P @ x + reg.c
        g += gradient if null is None else null.T @ gradient
        return AN, H, g

    def _closed_form(self, H: np.ndarray, g: np.ndarray) -> np.ndarray | None:
        """Minimiser of ½zᵀHz + gᵀz (H positive definite), or None if the solve fails.

        ``H`` is symmetric: its transpose is the same matrix, in the Fortran order LAPACK
        takes without a conversion.
        """
        _, z, info = lapack.dposv(H.T, -g)
        if info != 0 or np.count_nonzero(np.isfinite(z)) != z.size:
            return None
        return z

    def _qp(
        self,
        slot: int,
        H: np.ndarray,
        g: np.ndarray,
        null: np.ndarray | None,
        x: np.ndarray,
        base: _Limits,
    ) -> QpResult:
        """The level's QP in the step ``z``: box bounds at the top level, rows below it."""
        n = H.shape[0]
        none = self._empty_rows[:, :n]
        G = base.G
        if null is None:
            gx = G @ x
            qp = Qp(
                H, g, none, self._empty, G, base.h_l - gx, base.h_u - gx, base.x_l - x, base.x_u - x
            )
        else:
            rows = np.vstack([null, G @ null]) if G.shape[0] else null
            lower = np.concatenate([base.x_l - x, base.h_l - G @ x])
            upper = np.concatenate([base.x_u - x, base.h_u - G @ x])
            # Unbounded directions (the floating base) constrain nothing: leave them out.
            bounded = np.isfinite(lower) | np.isfinite(upper)
            if not bounded.all():
                rows, lower, upper = rows[bounded], lower[bounded], upper[bounded]
            qp = Qp(H, g, none, self._empty, rows, lower, upper, self._minus_inf[:n], self._inf[:n])
        result = self.backend.solve(slot, qp)
        if result.ok or self.fallback is None:
            return result
        retry = self.fallback.solve(slot, qp)
        retry.status = f"{result.status} -> {self.fallback.name} {retry.status}"
        return retry

    def _regularization_terms(self, regularizer: LevelProblem | None) -> _Regularization:
        eps = self.regularization
        if self._scaled_eye[0] != eps:  # changed since the last solve
            self._scaled_eye = (eps, eps * self._eye)
        scaled = self._scaled_eye[1]
        if regularizer is None:
            return _Regularization(eps, scaled)
        Aw = regularizer.A * regularizer.w[:, None]
        P = eps * (regularizer.A.T @ Aw) + REGULARIZER_RIDGE * self._eye
        return _Regularization(eps, scaled, P, -eps * (Aw.T @ regularizer.b))

    def _shrink_null_space(
        self, null: np.ndarray | None, AN: np.ndarray, w: np.ndarray
    ) -> np.ndarray:
        """Remove from ``N`` the directions the rows ``AN`` (in z coordinates) of weight
        ``w > 0`` now fix."""
        positive = w > 0
        if np.count_nonzero(positive) < w.size:
            AN = AN[positive]
        r = AN.shape[1]
        if AN.shape[0] == 0:
            return self._eye if null is None else null
        # Rank-revealing QR with column pivoting of ANᵀ (r × m): the first `rank` columns of
        # the complete Q span the fixed directions, the remaining ones the null space.
        qr, _, tau, _, info = lapack.dgeqp3(AN.T)
        diag = np.abs(qr.diagonal())
        scale = max(1.0, float(np.abs(AN).max()))
        rank = int(np.count_nonzero(diag > self.rank_tolerance * scale))
        if info != 0 or rank == 0:
            return self._eye if null is None else null
        if rank == r:
            return self._no_freedom
        # The remaining columns of Q: the reflectors applied to the last columns of I.
        complement, _, _ = lapack.dormqr(
            "L", "N", qr[:, : tau.size], tau, self._tail(r, rank), r - rank
        )
        return complement if null is None else null @ complement

    def _tail(self, r: int, rank: int) -> np.ndarray:
        """The last ``r - rank`` columns of the r × r identity, in Fortran order (cached)."""
        tail = self._tails.get((r, rank))
        if tail is None:
            tail = self._tails[(r, rank)] = np.asfortranarray(np.eye(r)[:, rank:])
        return tail
