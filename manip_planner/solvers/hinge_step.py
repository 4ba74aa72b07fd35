r"""The damped steps of one linearization, with the exact limit hinges (METHOD.md sections 8 and 23).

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
  hinge rows), packed per interval into a zero-padded array: one batched product gives
  every interval's Gram matrix ``sum w^2 m m^T`` (2D x 2D, on the supports of its
  interval) and ``sum w^2 (z0 - bound) m``. The products are written below 2D - 1 zero
  rows of a buffer that, read with strides (row + 1, row), is their upper triangles in
  LAPACK band layout: two slice additions put them into the band storage;
* the iterates are ranked by ``d^T H d = d.rhs - mu |d|^2 - sum_active w^2 (m.d)^2``
  from the system each solves; the predicted decrease of the step returned uses the
  quadratic form itself (:func:`_quad`).

The iterates are those of the formulation that forms each interval's Gram matrix of all
its rows with zero weights for the inactive ones, up to the summation order.
"""

from __future__ import annotations

import numpy as np
from numpy.lib.stride_tricks import as_strided

from manip_planner.solvers.banded import band_storage, solve_band_flat

__all__ = ["DampedSteps"]


def _quad(Dg: np.ndarray, U: np.ndarray, d: np.ndarray) -> float:
    """d^T H d for the block-tridiagonal H = (Dg, U), d of shape (n_blocks, D).

    The 3-operand einsums are kept although batched products are 2-8 times faster: their
    summation order is that of the recorded results, and plain GPMP2 on the paper scenario
    (start prior sigma 1e-6, an ill-conditioned H) shows another order at 1e-8 in its mean lambda."""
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
        # The interval products [G_t | r_t] (2D x (2D + 1)) are written below kd = 2D - 1 zero rows;
        # read with strides (row + 1, row) they are the upper triangles of G_t in band layout:
        # window[c, p] = G_t[p + c - kd, c] (zero where p + c < kd), Fortran order (column c, band row p).
        N, D2 = self.n - 1, 2 * self.D
        buf = np.zeros((N, D2 - 1 + D2, D2 + 1))
        self._products = buf[:, D2 - 1 :, :]
        row = buf.strides[1]
        self._windows = as_strided(buf, shape=(N, D2, D2), strides=(buf.strides[0], row + buf.strides[2], row))
        e = hinges.excess(z0)
        self.first = self._active(e)
        idx, ea, wa = self.first
        self.base = 0.5 * float(np.dot(wa * ea, ea))  # the hinge cost at z0
        self.first_terms = None
        terms = self._terms(*self.first)
        if terms is not None:  # kept: the band additions as one flat array, r copied
            band = np.zeros(self.ab_H.size)
            self._fold(band, terms[0])
            self.first_terms = (band, terms[1].copy())

    # ------------------------------------------------------------------ pieces
    def _active(self, e: np.ndarray):
        """(flat indices of the violated rows, their signed violations, their weights w^2)."""
        ef = e.reshape(-1)
        idx = ef.nonzero()[0]
        return idx, ef[idx], self.hinges.w2f[idx]

    def _terms(self, idx: np.ndarray, ea: np.ndarray, wa: np.ndarray):
        """What the rows ``idx`` (each against the bound its violation ``ea`` names, weights ``wa``) add:
        ``(windows (N, 2D, 2D), r (N, 2D))``, the upper triangles of their Gram matrices in band layout
        (for :meth:`_fold`) and ``sum w^2 (z0 - bound) m`` per interval (subtracted from the
        right-hand side); None without rows. Both are views of a buffer the next call overwrites.

        The rows of each interval are packed into a zero-padded array, so that all Gram matrices
        and right-hand sides come from one batched product over a few rows per interval."""
        if idx.size == 0:
            return None
        h = self.hinges
        N, D2 = self.n - 1, 2 * self.D
        t = idx // h.size  # interval of each row (idx is sorted)
        counts = np.bincount(t, minlength=N)
        slot = np.arange(idx.size) - (counts.cumsum() - counts)[t]  # position within its interval
        width = int(counts.max())
        M = h.Mf[idx]
        P = np.zeros((N, width, D2 + 1))
        P[t, slot, :D2] = M
        P[t, slot, D2] = self.z0f[idx] - np.where(ea > 0.0, h.hif[idx], h.lof[idx])
        PW = np.zeros((N, width, D2))
        PW[t, slot] = M * wa[:, None]
        np.matmul(PW.transpose(0, 2, 1), P, out=self._products)  # [G_t | r_t]
        return self._windows, self._products[:, :, D2]

    def _fold(self, ab_flat: np.ndarray, windows: np.ndarray) -> None:
        """Add the interval windows (N, 2D, 2D) of :meth:`_terms` to flat band storage in place
        (interval t's window covers the columns of supports t and t + 1)."""
        D = self.D
        ab = ab_flat.reshape(self.n, D, 2 * D)  # (support, column, band row)
        ab[:-1] += windows[:, :D]
        ab[1:] += windows[:, D:]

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
                rhs = Atbf
                d = self._solve(ab_mu.copy(), Atbf.copy())
            else:
                added, r = terms
                if k:
                    ab = ab_mu.copy()
                    self._fold(ab, added)
                else:
                    ab = ab_mu + added
                rhs = self.Atb.copy()
                rhs[:-1] -= r[:, : self.D]
                rhs[1:] -= r[:, self.D :]
                rhs = rhs.reshape(-1)
                d = self._solve(ab, rhs.copy())
            used, w_used = idx, wa
            Md = h.z(d)
            idx, ea, wa = self._active(h.excess(z0 + Md))  # also the next active set
            df = d.reshape(-1)
            dd = float(np.dot(df, df))
            rest = float(np.dot(Atbf, df)) + base - 0.5 * float(np.dot(wa * ea, ea))
            # d^T H d from the system d solves, (H + mu I + G) d = rhs (G: the Gram matrix of the rows
            # used): only to rank the iterates; the step's predicted decrease uses _quad
            mdu = Md.reshape(-1)[used]
            dHd = float(np.dot(rhs, df)) - mu * dd - float(np.dot(w_used * mdu, mdu))
            damped = rest - 0.5 * dHd - 0.5 * mu * dd
            if best is None or damped > best[2]:
                best = (d, rest, damped)
        d, rest, _ = best
        return d, rest - 0.5 * _quad(Dg, U, d)
