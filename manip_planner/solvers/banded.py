r"""Symmetric positive definite block-tridiagonal solves by banded LAPACK (METHOD.md section 5).

The normal equations of a trajectory graph on the support states ``X(0) .. X(N)`` are
block tridiagonal (diagonal blocks ``Dg[k]``, super-diagonal blocks ``U[k]``, each
D x D). As a band matrix of half-bandwidth ``kd = 2D - 1`` they are solved by one
banded Cholesky factorization and substitution (LAPACK ``dpbsv``): ``O(N D^3)``
arithmetic in one compiled call, where a block elimination in numpy takes about ten
small calls per block.

LAPACK: ``dpbsv`` of the OpenBLAS that numpy's wheel bundles, called through ctypes
(numpy has loaded it already; importing ``scipy.linalg`` for its wrapper would add
0.1-0.2 s to a one-shot ``manip-plan plan``). Without that library (e.g. a
distribution's numpy) scipy's ``dpbsv`` is used, imported on first use.

Threads: these systems are small (132 unknowns for N = 10 on a 6-joint arm). OpenBLAS
parallelizes the level-2 kernels of ``dpbtrf`` and, on a loaded machine, the
synchronization costs 10-40 times the arithmetic (measured: 0.4-3 ms against 20-70 us
for N = 10). The solve therefore asks the library for one thread in the calling thread
only (``openblas_set_num_threads_local``, OpenBLAS >= 0.3.27), and restores the previous
setting after the call. With another LAPACK the solve is the same, only without this limit.
"""

from __future__ import annotations

import ctypes
import pathlib
from functools import lru_cache
from typing import Callable, Optional

import numpy as np

__all__ = ["solve_block_tridiagonal", "solve_band", "solve_band_flat", "band_storage", "add_pair_blocks"]

_I64 = ctypes.POINTER(ctypes.c_int64)


def _find_lapack():
    """``(dpbsv, openblas_set_num_threads_local)`` of the OpenBLAS that numpy's wheel bundles (ILP64,
    already loaded with numpy), or ``(None, None)``: then scipy's ``dpbsv`` is used (imported on
    first use; importing ``scipy.linalg`` costs ~0.1-0.2 s of a one-shot process)."""
    try:
        libdir = pathlib.Path(np.__file__).resolve().parent.parent / "numpy.libs"
        for path in sorted(libdir.glob("libscipy_openblas64_*.so*")):
            lib = ctypes.CDLL(str(path))
            fn = getattr(lib, "scipy_dpbsv_64_", None)
            if fn is None:
                continue
            fn.argtypes = [
                ctypes.c_char_p,
                _I64,
                _I64,
                _I64,
                ctypes.c_void_p,
                _I64,
                ctypes.c_void_p,
                _I64,
                _I64,
                ctypes.c_size_t,
            ]
            fn.restype = None
            limit = getattr(lib, "openblas_set_num_threads_local", None)
            if limit is not None:
                limit.argtypes = [ctypes.c_int]
                limit.restype = ctypes.c_int
            return fn, limit
    except (OSError, AttributeError):
        pass
    return None, None


def _find_thread_limiter() -> Optional[Callable[[int], int]]:
    """``openblas_set_num_threads_local`` of the OpenBLAS bundled with scipy's wheel, or None."""
    try:
        import scipy

        libdir = pathlib.Path(scipy.__file__).resolve().parent.parent / "scipy.libs"
        for path in sorted(libdir.glob("libscipy_openblas*.so*")):
            fn = getattr(ctypes.CDLL(str(path)), "openblas_set_num_threads_local", None)
            if fn is not None:
                fn.argtypes = [ctypes.c_int]
                fn.restype = ctypes.c_int
                return fn
    except (OSError, AttributeError, ImportError):
        pass
    return None


_DPBSV, _NUMPY_THREADS_LOCAL = _find_lapack()
_SCIPY = []  # (scipy dpbsv, its thread limiter), filled on first use without _DPBSV


def _scipy_dpbsv():
    if not _SCIPY:
        from scipy.linalg.lapack import dpbsv

        _SCIPY.append((dpbsv, _find_thread_limiter()))
    return _SCIPY[0]


@lru_cache(maxsize=32)
def _lapack_args(m: int, kd1: int):
    """By-reference integer arguments (n, kd, nrhs, ldab, ldb) of one system size (LAPACK only reads them)."""
    return tuple(ctypes.byref(ctypes.c_int64(v)) for v in (m, kd1 - 1, 1, kd1, m))


def _pbsv(ab: np.ndarray, b: np.ndarray) -> int:
    """LAPACK ``dpbsv`` (upper) on Fortran-ordered ``ab`` (kd+1, m) and ``b`` (m,), both overwritten;
    returns LAPACK's info. One BLAS thread in the calling thread during the call (module notes)."""
    kd1, m = ab.shape
    if _DPBSV is not None:
        n, kd, nrhs, ldab, ldb = _lapack_args(m, kd1)  # read-only for LAPACK: shared
        info = ctypes.c_int64(0)  # written by LAPACK: one per call (thread safe)
        previous = _NUMPY_THREADS_LOCAL(1) if _NUMPY_THREADS_LOCAL is not None else None
        try:
            _DPBSV(b"U", n, kd, nrhs, ab.ctypes.data, ldab, b.ctypes.data, ldb, ctypes.byref(info), 1)
        finally:
            if previous is not None:
                _NUMPY_THREADS_LOCAL(previous)
        return int(info.value)
    dpbsv, limit = _scipy_dpbsv()
    previous = limit(1) if limit is not None else None
    try:
        _, x, info = dpbsv(ab, b.reshape(-1, 1), lower=0, overwrite_ab=1, overwrite_b=1)
    finally:
        if previous is not None:
            limit(previous)
    b[:] = x.reshape(-1)
    return int(info)


@lru_cache(maxsize=32)
def _band_index(n: int, D: int):
    """Flat positions (Fortran order) in upper band storage ``ab[kd + i - j, j] = A[i, j]`` (i <= j)
    of the upper triangles of the diagonal blocks (``Dg.reshape(n, D * D)[:, in_diag]``) and of
    every entry of the super-diagonal blocks (``U`` row-major)."""
    kd = 2 * D - 1
    iu, ju = np.triu_indices(D)
    in_diag = iu * D + ju
    k = np.arange(n)[:, None]
    diag = ((k * D + ju) * (kd + 1) + kd + iu - ju).ravel()
    ii, jj = np.meshgrid(np.arange(D), np.arange(D), indexing="ij")
    k = np.arange(max(n - 1, 0))[:, None]
    gi, gj = (k * D + ii.ravel()).ravel(), ((k + 1) * D + jj.ravel()).ravel()
    off = gj * (kd + 1) + kd + gi - gj
    for a in (in_diag, diag, off):
        a.setflags(write=False)
    return in_diag, diag, off


def band_storage(Dg: np.ndarray, U: np.ndarray) -> np.ndarray:
    """Upper band storage (2D, n D), Fortran order, of the block-tridiagonal matrix (Dg, U).

    Parameters
    ----------
    Dg : np.ndarray
        Shape (n, D, D): symmetric diagonal blocks.
    U : np.ndarray
        Shape (n - 1, D, D): super-diagonal blocks (block (k, k+1)).
    """
    n, D, _ = Dg.shape
    in_diag, diag, off = _band_index(n, D)
    ab = np.zeros((n * D, 2 * D)).T  # Fortran order: what LAPACK works on, no copy
    flat = ab.reshape(-1, order="F")  # a view
    flat[diag] = Dg.reshape(n, D * D)[:, in_diag].ravel()
    if n > 1:
        flat[off] = U.ravel()
    return ab


@lru_cache(maxsize=32)
def _pair_pattern(D: int):
    """Flat positions of a 2D x 2D block's upper triangle: in the block (row-major) and in band
    storage (Fortran order, relative to the block's first column).

    In upper band storage ``ab[kd + i - j, j]`` (kd = 2D - 1) the entry (a, b), a <= b, of the
    block of interval t sits at flat index ``(t D + b) (kd + 1) + kd + a - b``: the same pattern
    shifted by ``t D (kd + 1)`` for every interval.
    """
    kd = 2 * D - 1
    iu, ju = np.triu_indices(2 * D)
    in_block = iu * (2 * D) + ju
    in_band = ju * (kd + 1) + kd + iu - ju
    for a in (in_block, in_band):
        a.setflags(write=False)
    return in_block, in_band


def add_pair_blocks(ab: np.ndarray, G: np.ndarray, ts: Optional[np.ndarray] = None) -> None:
    """Add symmetric blocks ``G[k]`` (2D x 2D) on the supports (t, t+1) to band storage ab in place.

    Parameters
    ----------
    ab : np.ndarray
        Upper band storage (2D, n D) of :func:`band_storage` (Fortran order).
    G : np.ndarray
        Shape (k, 2D, 2D).
    ts : np.ndarray, optional
        Shape (k,): distinct interval indices t of the blocks; default ``0 .. k-1``.
    """
    k, D2, _ = G.shape
    if k == 0:
        return
    D = D2 // 2
    ts = np.arange(k) if ts is None else np.asarray(ts, dtype=np.int64)
    in_block, in_band = _pair_pattern(D)
    flat = ab.reshape(-1, order="F")  # a view of Fortran-ordered ab
    if not np.shares_memory(flat, ab):
        raise ValueError("band storage must be Fortran-ordered")
    positions = (ts[:, None] * (D * D2) + in_band).ravel()
    values = G.reshape(k, D2 * D2)[:, in_block].ravel()
    # neighbouring intervals share a diagonal block: bincount accumulates the repeated positions
    flat += np.bincount(positions, weights=values, minlength=flat.size)


def solve_band(ab: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Solve the symmetric positive definite system in upper band storage ``ab`` (overwritten).

    Parameters
    ----------
    ab : np.ndarray
        Shape (kd + 1, m), Fortran order (e.g. from :func:`band_storage`); destroyed.
    rhs : np.ndarray
        Shape (n, D) with ``n D = m``.

    Returns
    -------
    np.ndarray
        Shape (n, D).

    Raises
    ------
    numpy.linalg.LinAlgError
        When the matrix is not numerically positive definite.
    """
    n, D = rhs.shape
    b = np.array(rhs, dtype=float).reshape(-1)  # a fresh contiguous copy, overwritten by the solution
    if not ab.flags.f_contiguous or ab.dtype != np.float64:
        ab = np.asfortranarray(ab, dtype=np.float64)
    info = _pbsv(ab, b)
    if info != 0:
        raise np.linalg.LinAlgError(f"banded system not positive definite (LAPACK dpbsv info {info})")
    return b.reshape(n, D)


def solve_band_flat(ab: np.ndarray, b: np.ndarray) -> None:
    """:func:`solve_band` without copies or checks: ``ab`` (kd + 1, m) Fortran-ordered float64 (destroyed),
    ``b`` (m,) contiguous float64, overwritten by the solution.

    Raises
    ------
    numpy.linalg.LinAlgError
        When the matrix is not numerically positive definite.
    """
    info = _pbsv(ab, b)
    if info != 0:
        raise np.linalg.LinAlgError(f"banded system not positive definite (LAPACK dpbsv info {info})")


def solve_block_tridiagonal(Dg: np.ndarray, U: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Solve the symmetric positive definite block-tridiagonal system ``(Dg, U) d = rhs``.

    Parameters
    ----------
    Dg : np.ndarray
        Shape (n, D, D): diagonal blocks (only their upper triangles are read).
    U : np.ndarray
        Shape (n - 1, D, D): super-diagonal blocks.
    rhs : np.ndarray
        Shape (n, D).

    Returns
    -------
    np.ndarray
        Shape (n, D): the solution.

    Raises
    ------
    numpy.linalg.LinAlgError
        When the matrix is not numerically positive definite (or not finite).
    """
    return solve_band(band_storage(Dg, U), rhs)
