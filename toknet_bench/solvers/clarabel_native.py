"""``clarabel-native``: Clarabel called directly, one solver object kept across steps.

Cones: a zero cone for ``Υw = b`` and a nonnegative cone for the finite bounds
(``w_j ≤ ub_j`` and ``−w_j ≤ −lb_j``; an infinite ``k_max`` row is left out). The P (dense upper
triangle) and A patterns are fixed, so each step only overwrites the values with
``solver.update(P=, q=, A=, b=)``; this needs ``presolve_enable = False`` and
``input_sparse_dropzeros = False``, which the adapter forces. Clarabel is an interior-point
method and does not warm-start from a previous iterate: the saving is the skipped setup.
With ``warm=False`` the solver is rebuilt every call. Rows G w ≤ h_G (the torque limit) join
the nonnegative cone ahead of the bounds (``h_G − G w ≥ 0``; G's every entry stored, so the
pattern stays fixed while their number does).
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from ..problem.formulation import KinematicQP
from .base import QPSolver, Solution, register_solver
from .osqp_native import triu_pattern
from .settings import CLARABEL


def _dense_rows(qp: KinematicQP) -> tuple[np.ndarray, np.ndarray]:
    """The dense block of A and its right-hand side: ``(Υ, b)``, or with rows
    ``([Υ; G], [b; h_G])`` (an infinite h_G entry as 1e20)."""
    if qp.G is None:
        return qp.upsilon, qp.b
    return np.vstack((qp.upsilon, qp.G)), np.concatenate((qp.b, np.minimum(qp.h_G, 1e20)))


def _constraints(qp: KinematicQP) -> tuple[sp.csc_matrix, np.ndarray, int, np.ndarray, np.ndarray]:
    """``A = [Υ; G]``, ``b = [b; h]`` with G the finite-bound rows (the QP's own rows G w ≤ h_G,
    where it has them, in the dense block first: :func:`_dense_rows`); returns (A, b, m_eq,
    iu, il)."""
    U, rhs = _dense_rows(qp)
    m, N = U.shape
    iu = np.flatnonzero(np.isfinite(qp.ub))
    il = np.flatnonzero(np.isfinite(qp.lb))
    G = sp.vstack([sp.eye(N, format="csr")[iu], -sp.eye(N, format="csr")[il]])
    # keep every Υ entry stored even if it is exactly zero (fixed pattern for updates)
    A = sp.csc_matrix(_dense_block_pattern(U, G.tocsc()), shape=(m + len(iu) + len(il), N))
    h = np.concatenate([qp.ub[iu], -qp.lb[il]])
    return A, np.concatenate([rhs, h]), qp.m, iu, il


def _dense_block_pattern(U: np.ndarray, G: sp.csc_matrix) -> tuple:
    m, N = U.shape
    data, rows, indptr = [], [], [0]
    for j in range(N):
        g0, g1 = G.indptr[j], G.indptr[j + 1]
        data.append(U[:, j])
        data.append(G.data[g0:g1])
        rows.append(np.arange(m))
        rows.append(m + G.indices[g0:g1])
        indptr.append(indptr[-1] + m + (g1 - g0))
    return np.concatenate(data), np.concatenate(rows), np.array(indptr)


#: Clarabel's failure statuses (``SolverStatus`` names) → cause claims (docs/design.md §6).
CLARABEL_STATUS_CAUSES = {
    "AlmostSolved": "inaccurate",
    "PrimalInfeasible": "infeasible",
    "DualInfeasible": "infeasible",
    "AlmostPrimalInfeasible": "infeasible",
    "AlmostDualInfeasible": "infeasible",
    "MaxIterations": "max_iter",
    "MaxTime": "time_limit",
    "NumericalError": "error",
    "InsufficientProgress": "error",
    "CallbackTerminated": "error",
    "Unsolved": "error",
}


class ClarabelNative(QPSolver):
    """Clarabel with a persistent solver object and in-place data updates."""

    name = "clarabel-native"
    fallback_backend = "clarabel"
    library = CLARABEL
    status_causes = CLARABEL_STATUS_CAUSES

    def __init__(self, settings: dict | None = None, warm: bool = True) -> None:
        super().__init__(settings)
        self.warm = warm
        self._solver = None
        self._key: tuple | None = None

    def reset(self) -> None:
        self._solver = None
        self._key = None

    def _solve(self, qp: KinematicQP, warm_start: np.ndarray | None) -> Solution:
        import clarabel

        t0 = time.perf_counter()
        N = qp.n + 1
        P, _, U = qp.objective()  # P includes ρ and the smoothing σ
        rows, cols, indptr = triu_pattern(N)
        Px = P[rows, cols]
        iu = np.flatnonzero(np.isfinite(qp.ub))
        il = np.flatnonzero(np.isfinite(qp.lb))
        r = 0 if qp.G is None else qp.G.shape[0]
        key = (qp.m, N, tuple(iu), tuple(il), r)
        fresh = (not self.warm) or self._solver is None or self._key != key
        m = qp.m
        D, rhs = _dense_rows(qp) if r else (U, qp.b)
        b = np.concatenate([rhs, qp.ub[iu], -qp.lb[il]])
        if fresh:
            A, b, m, iu, il = _constraints(qp)
            # where Υ's entries sit in A's CSC data (column-major, Υ first in each column)
            self._u_pos = np.concatenate([A.indptr[j] + np.arange(m + r) for j in range(N)])
            self._a_data = A.data.copy()
            settings = clarabel.DefaultSettings()
            settings.verbose = False
            for k, v in self.settings.items():
                setattr(settings, k, v)
            settings.presolve_enable = False
            settings.input_sparse_dropzeros = False
            cones = [clarabel.ZeroConeT(m)]
            if r + len(iu) + len(il):
                cones.append(clarabel.NonnegativeConeT(r + len(iu) + len(il)))
            Pm = sp.csc_matrix((Px, rows, indptr), shape=(N, N))
            self._solver = clarabel.DefaultSolver(Pm, qp.linear, A, b, cones, settings)
            self._key = key
        else:
            a_data = self._a_data.copy()
            a_data[self._u_pos] = D.ravel(order="F")  # the bound rows' ±1 entries stay
            self._solver.update(P=Px, q=qp.linear, A=a_data, b=b)
        t1 = time.perf_counter()
        res = self._solver.solve()
        t2 = time.perf_counter()
        found = res.status == clarabel.SolverStatus.Solved
        status = str(res.status).split(".")[-1]
        x = np.array(res.x, dtype=float)
        z = np.array(res.z, dtype=float)
        z_box = np.zeros(N)
        z_box[iu] += z[m + r : m + r + len(iu)]
        z_box[il] -= z[m + r + len(iu) :]
        return Solution(
            w=x,
            status=status,
            found=found,
            solve_time_s=t2 - t1,
            build_time_s=t1 - t0,
            iterations=int(res.iterations),
            y=z[:m],
            z_box=z_box,
            reason="" if found else f"clarabel status: {status}",
            info={"status": status, "setup": fresh, "solver_solve_time_s": float(res.solve_time)},
            z=z[m:m + r] if r else None,
        )


register_solver("clarabel-native", ClarabelNative, modules=("clarabel",), twin="clarabel")
