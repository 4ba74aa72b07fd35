r"""The damped steps of one linearization, with the exact limit hinges (METHOD.md sections 8 and 20).

:func:`manip_planner.solvers.chain_lm.optimize_problem` minimizes, for each trial damping mu,

    phi(d) = -Atb.d + 1/2 d^T (H + mu I) d + 1/2 sum_r w_r^2 hinge_r(z0_r + m_r.d)^2,

H = (Dg, U) block tridiagonal, by a semismooth Newton (active-set) iteration: with the rows
violated at the current iterate, each against the bound it violates there, phi is
quadratic, and its minimizer is the next iterate (at most ``max_solves`` solves, stopping
when an active set repeats; the iterate of lowest phi is the step). :class:`DampedSteps`
holds what the trials of one linearization share, so that a trial costs one banded
factorization per active set and a few small array operations:

* the smooth system in LAPACK band storage, formed once (a trial adds mu to its diagonal);
* the rows violated at the linearization point (the first active set of every trial) and
  their contribution to the matrix and the right-hand side, formed once;
* for the later active sets, only the active rows are gathered (tens of the hundreds of
  hinge rows): each adds the upper triangle of ``w^2 m m^T`` (2D x 2D, on the supports of
  its interval) to the band storage and ``w^2 (z0 - bound) m`` to the right-hand side,
  in one ``bincount`` each.

The iterates are the same as those of a formulation that forms each interval's Gram
matrix of all its rows (zero weights for the inactive ones), up to the summation order.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from manip_planner.solvers.banded import band_storage, solve_band_flat

__all__ = ["DampedSteps"]


@lru_cache(maxsize=16)
def _fold_pattern(N: int, D: int):
    """Flat positions, in the array ``R`` (N, 2D, 2D + 1) of the interval products ``[G | r]``, of the upper
    triangles of the Gram matrices G, and their flat positions in upper band storage (Fortran
    order, kd = 2D - 1) of the n = N + 1 supports: interval t's block sits on supports (t, t+1)."""
    kd = 2 * D - 1
    iu, ju = np.triu_indices(2 * D)
    t = np.arange(N)[:, None]
    in_R = (t * (2 * D * (2 * D + 1)) + iu * (2 * D + 1) + ju).ravel()
    in_band = (t * (D * 2 * D) + ju * (kd + 1) + kd + iu - ju).ravel()
    for a in (in_R, in_band):
        a.setflags(write=False)
    return in_R, in_band


def _quad(Dg: np.ndarray, U: np.ndarray, d: np.ndarray) -> float:
    """d^T H d for the block-tridiagonal H = (Dg, U), d of shape (n_blocks, D)."""
    diag = np.einsum("ki,kij,kj->", d, Dg, d)
    off = np.einsum("ki,kij,kj->", d[:-1], U, d[1:])
    return float(diag + 2.0 * off)


class DampedSteps:
    """The trial steps of one linearization (module notes).

    Parameters
    ----------
    Dg, U, Atb : np.ndarray
        The Gauss-Newton normal equations without the hinges: diagonal blocks (n, D, D),
        super-diagonal blocks (n - 1, D, D), right-hand side (n, D) (whitened units).
    hinges : HingeRows
        The exact hinge rows (:class:`~manip_planner.solvers.chain_lm.HingeRows`).
    z0 : np.ndarray or None
        Shape (n - 1, rows): the hinge arguments at the linearization point (None without hinges).
    max_solves : int
        Active-set solves per trial at most.
    """

    def __init__(self, Dg, U, Atb, hinges, z0, max_solves: int):
        self.Dg, self.U, self.Atb = Dg, U, Atb
        self.n, self.D = Atb.shape
        self.Atbf = Atb.reshape(-1)
        self.ab_H = band_storage(Dg, U)  # (2D, n D), Fortran order
        self.hinges = hinges
        self.max_solves = int(max_solves)
        if hinges.empty:
            return
        self.z0 = z0
        self.z0f = z0.reshape(-1)
        e = hinges.excess(z0)
        self.first = self._active(e)
        idx, ea, wa = self.first
        self.base = 0.5 * float(np.dot(wa * ea, ea))  # the hinge cost at z0
        self.first_terms = self._terms(*self.first)

    # ------------------------------------------------------------------ pieces
    def _active(self, e: np.ndarray):
        """(flat indices of the violated rows, their signed violations, their weights w^2)."""
        ef = e.reshape(-1)
        idx = ef.nonzero()[0]
        return idx, ef[idx], self.hinges.w2f[idx]

    def _terms(self, idx: np.ndarray, ea: np.ndarray, wa: np.ndarray):
        """What the rows ``idx`` (each against the bound its violation ``ea`` names, weights ``wa``) add:
        ``(band (L,), r (N, 2D))``, the upper triangles of their Gram matrices in flat band storage and
        ``sum w^2 (z0 - bound) m`` per interval (subtracted from the right-hand side); None without rows.

        The rows of each interval are packed into a zero-padded array, so that all Gram matrices
        and right-hand sides come from one batched product over a few rows per interval."""
        if idx.size == 0:
            return None
        h = self.hinges
        N, D2 = self.n - 1, 2 * self.D
        t = idx // h.size  # interval of each row (idx is sorted)
        counts = np.bincount(t, minlength=N)
        slot = np.arange(idx.size) - (np.cumsum(counts) - counts)[t]  # position within its interval
        width = int(counts.max())
        M = h.Mf[idx]
        P = np.zeros((N, width, D2 + 1))
        P[t, slot, :D2] = M
        P[t, slot, D2] = self.z0f[idx] - np.where(ea > 0.0, h.hif[idx], h.lof[idx])
        PW = np.zeros((N, width, D2))
        PW[t, slot] = M * wa[:, None]
        R = np.matmul(PW.transpose(0, 2, 1), P)  # (N, 2D, 2D + 1): [G_t | r_t]
        in_R, in_band = _fold_pattern(N, self.D)
        band = np.bincount(in_band, R.reshape(-1)[in_R], minlength=self.ab_H.size)
        return band, R[:, :, D2]

    def _solve(self, ab_flat: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Solve (band ``ab_flat``, destroyed) d = b (overwritten); d of shape (n, D)."""
        m = self.n * self.D
        solve_band_flat(ab_flat.reshape(m, 2 * self.D).T, b)
        return b.reshape(self.n, self.D)

    # ------------------------------------------------------------------ the step
    def step(self, mu: float):
        """The step for damping ``mu``: ``(d (n, D), predicted decrease of the undamped model at d)``.

        Raises
        ------
        numpy.linalg.LinAlgError
            When a system is not numerically positive definite.
        """
        ab_mu = self.ab_H.copy(order="F")
        ab_mu[-1] += mu  # row kd of upper band storage: the diagonal
        ab_mu = ab_mu.reshape(-1, order="F")  # a flat view
        Atbf, Dg, U = self.Atbf, self.Dg, self.U
        if self.hinges.empty:
            d = self._solve(ab_mu, Atbf.copy())
            return d, float(np.dot(Atbf, d.reshape(-1))) - 0.5 * _quad(Dg, U, d)
        h = self.hinges
        z0, base = self.z0, self.base
        idx, ea, wa = self.first
        terms = self.first_terms
        best = None
        seen = set()
        for k in range(self.max_solves):
            key = idx.tobytes()
            if key in seen:
                break
            seen.add(key)
            if k:
                terms = self._terms(idx, ea, wa)
            if terms is None:
                d = self._solve(ab_mu.copy(), Atbf.copy())
            else:
                band, r = terms
                rhs = self.Atb.copy()
                rhs[:-1] -= r[:, : self.D]
                rhs[1:] -= r[:, self.D :]
                d = self._solve(ab_mu + band, rhs.reshape(-1))
            idx, ea, wa = self._active(h.excess(z0 + h.z(d)))  # also the next active set
            df = d.reshape(-1)
            predicted = float(np.dot(Atbf, df)) - 0.5 * _quad(Dg, U, d) + base - 0.5 * float(np.dot(wa * ea, ea))
            damped = predicted - 0.5 * mu * float(np.dot(df, df))
            if best is None or damped > best[2]:
                best = (d, predicted, damped)
        return best[0], best[1]
