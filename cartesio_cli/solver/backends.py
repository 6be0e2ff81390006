"""Dense QP back-ends behind one small interface: ``solve(slot, Qp) -> QpResult``."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from cartesio_cli.errors import CartesioError


@dataclass(slots=True)
class Qp:
    """One dense QP: ``min ½ xᵀPx + cᵀx  s.t.  A x = b,  h_l <= G x <= h_u,  x_l <= x <= x_u``.

    Nothing is copied: the fields may be views of preallocated arrays. ``A``/``G`` with zero
    rows mean no equalities/inequality rows; infinite bounds (``h_*``, ``x_*``) bound nothing.
    """

    P: np.ndarray
    c: np.ndarray
    A: np.ndarray
    b: np.ndarray
    G: np.ndarray
    h_l: np.ndarray
    h_u: np.ndarray
    x_l: np.ndarray
    x_u: np.ndarray

    @property
    def dims(self) -> tuple[int, int, int]:
        """Unknowns, equality rows and inequality rows."""
        return self.P.shape[0], self.A.shape[0], self.G.shape[0]


@dataclass
class QpResult:
    """Solution of one QP: ``ok`` is False when the back-end did not report success."""

    ok: bool
    x: np.ndarray
    status: str


class QpBackend(Protocol):
    """A dense QP solver; ``slot`` identifies the problem so solver objects can be reused."""

    name: str

    def solve(self, slot: int, qp: Qp) -> QpResult: ...


class PiqpBackend:
    """PIQP's dense interior-point solver; one solver object per slot, updated in place."""

    name = "piqp"

    def __init__(self, tolerance: float = 1e-9) -> None:
        import piqp

        self._piqp = piqp
        self.tolerance = tolerance
        self._solvers: dict[int, tuple[tuple[int, int, int], object]] = {}

    def _new_solver(self) -> object:
        solver = self._piqp.DenseSolver()
        solver.settings.eps_abs = self.tolerance
        solver.settings.eps_rel = self.tolerance
        solver.settings.max_iter = 100
        solver.settings.compute_timings = False
        solver.settings.verbose = False
        return solver

    def solve(self, slot: int, qp: Qp) -> QpResult:
        """Solve ``qp``, reusing the slot's solver object while the dimensions are the same."""
        shape = qp.dims
        has_eq, has_in = shape[1] > 0, shape[2] > 0
        args = dict(
            P=np.asfortranarray(qp.P),
            c=qp.c,
            A=np.asfortranarray(qp.A) if has_eq else None,
            b=qp.b if has_eq else None,
            G=np.asfortranarray(qp.G) if has_in else None,
            h_l=qp.h_l if has_in else None,
            h_u=qp.h_u if has_in else None,
            x_l=qp.x_l,
            x_u=qp.x_u,
        )
        cached = self._solvers.get(slot)
        if cached is not None and cached[0] == shape:
            solver = cached[1]
            solver.update(**args)  # type: ignore[attr-defined]
        else:
            solver = self._new_solver()
            solver.setup(**args)  # type: ignore[attr-defined]
            self._solvers[slot] = (shape, solver)
        status = solver.solve()  # type: ignore[attr-defined]
        x = solver.result.x  # type: ignore[attr-defined]
        ok = status == self._piqp.PIQP_SOLVED and bool(np.all(np.isfinite(x)))
        return QpResult(ok, np.array(x), str(status).rsplit(".", 1)[-1])


class DaqpBackend:
    """DAQP's dual active-set solver (bounds and rows in one call; ±inf clipped to ±1e30)."""

    name = "daqp"
    _INF = 1e30

    def __init__(self, tolerance: float = 1e-9) -> None:
        import daqp

        self._daqp = daqp
        self.tolerance = tolerance

    def solve(self, slot: int, qp: Qp) -> QpResult:
        """Solve ``qp`` (DAQP keeps no state between calls: ``slot`` is unused)."""
        rows = np.vstack([qp.A, qp.G]) if qp.G.shape[0] else qp.A
        upper = np.concatenate([qp.x_u, qp.b, qp.h_u]).clip(-self._INF, self._INF)
        lower = np.concatenate([qp.x_l, qp.b, qp.h_l]).clip(-self._INF, self._INF)
        sense = np.zeros(upper.size, dtype=np.int32)
        sense[qp.x_u.size : qp.x_u.size + qp.b.size] = 5  # DAQP's flag for an equality row
        x, _, flag, _ = self._daqp.solve(
            np.ascontiguousarray(qp.P), qp.c, np.ascontiguousarray(rows), upper, lower, sense
        )
        ok = flag >= 1 and bool(np.all(np.isfinite(x)))
        return QpResult(ok, np.asarray(x), f"exitflag {flag}")


def make_backend(name: str, tolerance: float = 1e-9) -> QpBackend:
    """A back-end by name (``piqp`` or ``daqp``)."""
    if name == "piqp":
        return PiqpBackend(tolerance)
    if name == "daqp":
        try:
            return DaqpBackend(tolerance)
        except ImportError:
            raise CartesioError(
                "back_end 'daqp' needs the daqp package (pip install daqp)"
            ) from None
    raise CartesioError(f"unknown QP back-end '{name}' (available: piqp, daqp)")
