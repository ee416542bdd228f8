"""Control allocation for any airframe: from the wrench [T, tau_x, tau_y, tau_z] to N rotor thrusts within limits.

The effectiveness matrix B (4 x N, :meth:`~quadsim.physics.airframe.Airframe.effectiveness`) maps rotor thrusts f (N)
to the wrench u = B f (N, N m). :class:`Allocator` inverts it for the healthy rotors under their limits
``kf_i omega_min^2 <= f_i <= kf_i omega_max^2``, with failed rotors removed from B (their thrust fixed at 0, or at a
stuck value) as PX4's control allocator does, and reports what saturation took: the wrench error
``B f - u`` (:class:`AllocationResult`).

The allocation, per row u (vectorised over a leading axis of vehicles or samples):

1. Unconstrained: ``f = P (u - B_failed f_stuck)`` with P the exact inverse B_h^-1 when the healthy rotors are as
   many as the allocated axes (a healthy quad), else the minimum-norm pseudo-inverse B_h^+ = B_h^T (B_h B_h^T)^-1
   (a hexacopter). One matrix product for all rows; when every f_i is within its limits this is the answer, and it
   is the smallest-norm f that gives u exactly.
2. Redistributed pseudo-inverse (``method="rpi"``, the default): rows with a rotor out of its limits fix those rotors
   at the limit they crossed and re-solve the rest of the wrench with the pseudo-inverse of the still-free columns,
   until no free rotor is out of its limits (at most N passes; batched ``numpy.linalg.pinv``).
3. ``method="lsq"``: bounded least squares ``min ||W (B_h f - u')||, lo <= f <= hi`` with
   :func:`scipy.optimize.lsq_linear` (BVLS), one call per saturated row: the smallest wrench error there is.
   ``method="rpi+lsq"`` runs (2), then (3) on the rows where (2) left an error.

Why ``rpi`` by default (measured with :func:`compare_methods`: ``paper``, ``firefly`` healthy and with rotor 1 lost,
``firefly_ppnnpn`` with rotor 1 lost, 2 000 wrenches drawn around hover, 38-90 % of them attainable; 2026-12-18 on
the 2-core machine under a load of about 8, so absolute times are inflated and only their ratios count):

* accuracy: every method met every attainable wrench of these draws exactly (to 1e-9 m g), RPI included (it fixes
  rotors greedily and is not guaranteed to; it missed none here). On the unattainable ones
  RPI's wrench error exceeds the least-squares optimum by 3e-5 to 0.07 on average (norm of the [N, N m] error),
  0.02 to 4 at worst; ``lsq`` and ``rpi+lsq`` reach the optimum (to 1e-14).
* cost per wrench in one batched call of 2 000 rows: RPI 12-53 us, ``lsq`` 350-960 us (one ``lsq_linear`` call per
  saturated row, its Python set-up dominates), ``rpi+lsq`` 160-880 us; a single-wrench call within limits costs
  the same for all three (the pseudo-inverse pass).

So RPI is exact where it matters (attainable wrenches), vectorised and 15-30 times cheaper; choose ``rpi+lsq`` when
the degraded wrench of an unattainable request must be the least-squares best (after a rotor loss, say), at
``lsq``'s cost on those rows only.

An allocation whose healthy columns cannot span the allocated axes (rank < number of axes: a quad with a rotor lost,
which cannot hold T, tau_x, tau_y and tau_z at once) is a :class:`ValueError` naming the airframe, the failed rotors
and the rank, never a silent least-squares fallback: give up yaw with ``axes=(0, 1, 2)`` (Mueller and D'Andrea 2014).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from quadsim.physics.airframe import Airframe

__all__ = ["METHODS", "AllocationResult", "Allocator", "compare_methods"]

#: Allocation methods of :class:`Allocator` (module docstring).
METHODS = ("rpi", "lsq", "rpi+lsq")
#: Relative wrench error (of the scale m g) below which an allocation counts as exact.
EXACT_TOLERANCE = 1e-9
_AXIS_NAMES = ("T", "tau_x", "tau_y", "tau_z")


@dataclass(frozen=True)
class AllocationResult:
    """Rotor thrusts of :meth:`Allocator.allocate` and what they achieve.

    Attributes
    ----------
    thrusts
        (..., N) rotor thrusts (N), within the limits; failed rotors at their fixed thrust.
    requested, achieved
        (..., 4) the wrench asked for and ``B f`` (N, N m).
    saturated
        (..., N) healthy rotors at one of their limits.
    axes
        The allocated axes (0 = T, 1..3 = tau_x, tau_y, tau_z); the others are not controlled.
    tolerance
        Wrench error (N or N m) below which an allocated axis counts as achieved.
    unconstrained
        (..., N) the thrusts of step 1 (module docstring) before any limit: the exact / minimum-norm solution for
        the healthy rotors, the fixed thrust for failed ones (N). ``unconstrained - thrusts`` is what the limits
        took, the closed loop's saturation record.
    """

    thrusts: np.ndarray
    requested: np.ndarray
    achieved: np.ndarray
    saturated: np.ndarray
    axes: tuple[int, ...]
    tolerance: float
    unconstrained: np.ndarray | None = None

    @property
    def error(self) -> np.ndarray:
        """(..., 4) wrench error ``B f - u`` (N, N m) on the allocated axes, 0 on the others."""
        err = self.achieved - self.requested
        mask = np.zeros(4, dtype=bool)
        mask[list(self.axes)] = True
        return np.where(mask, err, 0.0)

    @property
    def exact(self) -> np.ndarray:
        """(...,) whether every allocated axis was achieved (within :attr:`tolerance`)."""
        return np.all(np.abs(self.error) <= self.tolerance, axis=-1)

    def describe(self) -> str:
        """e.g. ``row 0: tau_z short by 0.0123 N m; rotors 2, 5 at a limit``; empty when every row is exact."""
        err = np.atleast_2d(self.error)
        sat = np.atleast_2d(self.saturated)
        parts = []
        for row, (e, s) in enumerate(zip(err, sat, strict=True)):
            missed = [f"{_AXIS_NAMES[k]} off by {e[k]:+.3g}" for k in self.axes if abs(e[k]) > self.tolerance]
            if missed:
                rotors = ", ".join(str(i + 1) for i in np.flatnonzero(s))
                parts.append(f"row {row}: {'; '.join(missed)} (rotors {rotors or 'none'} at a limit)")
        return "\n".join(parts)


class Allocator:
    """Rotor thrusts for a wrench [T, tau_x, tau_y, tau_z], for any airframe, with failed rotors and limits.

    Parameters
    ----------
    airframe
        The vehicle: its effectiveness matrix B and rotor thrust limits.
    failed
        (N,) boolean mask (or rotor indices, 0-based) of failed rotors: their columns leave B.
    stuck
        (N,) thrusts (N) the failed rotors keep (default 0: stopped); ignored for healthy rotors, each within
        [0, kf omega_max^2].
    axes
        The wrench axes to allocate (0 = T, 1 = tau_x, 2 = tau_y, 3 = tau_z); ``(0, 1, 2)`` gives up yaw.
    method
        One of :data:`METHODS` (module docstring).
    weights
        (4,) positive weights of the wrench axes in the least-squares error when saturated (default 1 each).

    Raises
    ------
    ValueError
        When the healthy rotors' B has rank below the number of allocated axes (the message names the airframe,
        the failed rotors and the rank), or an argument is out of its range.
    """

    def __init__(
        self,
        airframe: Airframe,
        *,
        failed: Sequence[bool] | Sequence[int] | np.ndarray | None = None,
        stuck: Sequence[float] | np.ndarray | None = None,
        axes: Sequence[int] = (0, 1, 2, 3),
        method: str = "rpi",
        weights: Sequence[float] | np.ndarray | None = None,
    ) -> None:
        n = airframe.n_rotors
        self.airframe = airframe
        self.failed = _failed_mask(failed, n)
        if method not in METHODS:
            raise ValueError(f"method must be one of {list(METHODS)}, got {method!r}")
        self.method = method
        axes_t = tuple(int(a) for a in axes)
        if not axes_t or sorted(set(axes_t)) != list(axes_t) or not all(0 <= a <= 3 for a in axes_t):
            raise ValueError(f"axes must be increasing distinct indices in 0..3 (T, tau_x, tau_y, tau_z), got {axes!r}")
        self.axes = axes_t
        w = np.ones(4) if weights is None else np.asarray(weights, dtype=float)
        if w.shape != (4,) or not np.all(np.isfinite(w)) or np.any(w <= 0):
            raise ValueError(f"weights must be 4 finite numbers > 0, got {weights!r}")
        self.weights = w
        hi_all = airframe.thrust_max
        stuck_arr = np.zeros(n) if stuck is None else np.asarray(stuck, dtype=float)
        if stuck_arr.shape != (n,) or not np.all(np.isfinite(stuck_arr)):
            raise ValueError(f"stuck must be {n} finite thrusts (N), got {stuck!r}")
        bad = self.failed & ((stuck_arr < 0) | (stuck_arr > hi_all))
        if np.any(bad):
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(f"stuck thrust of rotor {i + 1} must be in [0, {hi_all[i]:g}] N, got {stuck_arr[i]!r}")
        self.stuck = np.where(self.failed, stuck_arr, 0.0)

        B = airframe.effectiveness()
        self.matrix = B
        self.healthy = np.flatnonzero(~self.failed)
        self._B_h = B[:, self.healthy]
        self._offset = B[:, self.failed] @ self.stuck[self.failed]  # wrench of the failed rotors (N, N m)
        self._axes = np.array(self.axes)
        self._W = self.weights[self._axes]
        A = self._W[:, None] * self._B_h[self._axes]  # weighted rows of the allocated axes
        rank = int(np.linalg.matrix_rank(A)) if A.size else 0
        if rank < len(self.axes):
            lost = ", ".join(str(i + 1) for i in np.flatnonzero(self.failed)) or "none"
            names = ", ".join(_AXIS_NAMES[a] for a in self.axes)
            raise ValueError(
                f"airframe {airframe.name!r} (failed rotors: {lost}): the healthy rotors' effectiveness matrix has "
                f"rank {rank} < {len(self.axes)} on the axes [{names}], so these cannot be set independently; "
                "allocate fewer axes (axes=(0, 1, 2) gives up yaw) or fail fewer rotors"
            )
        self._A = A
        self._P = np.linalg.inv(A) if A.shape[0] == A.shape[1] else np.linalg.pinv(A)
        self.lower = airframe.thrust_min[self.healthy]
        self.upper = airframe.thrust_max[self.healthy]
        #: Wrench error (N, N m) below which an axis counts as achieved: EXACT_TOLERANCE of m g.
        self.tolerance = EXACT_TOLERANCE * airframe.hover_thrust
        tol = 1e-12 * max(float(self.upper.max()), 1.0)
        self._lower_tol, self._upper_tol = self.lower - tol, self.upper + tol
        #: No failed rotor, every axis, unit weights: the target is the wrench itself (the same numbers, fewer steps).
        self._plain = not self.failed.any() and self.axes == (0, 1, 2, 3) and bool(np.all(self.weights == 1.0))

    # ------------------------------------------------------------------ allocation
    def allocate(self, wrench: np.ndarray) -> AllocationResult:
        """Rotor thrusts (..., N) for the wrench (..., 4) [T, tau_x, tau_y, tau_z] (N, N m); any leading shape."""
        u = np.asarray(wrench, dtype=float)
        if u.shape[-1:] != (4,) or not np.all(np.isfinite(u)):
            raise ValueError(f"wrench must be finite [T, tau_x, tau_y, tau_z] rows (..., 4), got shape {u.shape}")
        lead = u.shape[:-1]
        unconstrained, thrusts = self.thrusts(u.reshape(-1, 4))
        achieved = thrusts @ self.matrix.T
        saturated = np.zeros_like(thrusts, dtype=bool)
        span = np.maximum(self.upper - self.lower, 1.0)
        f = thrusts[:, self.healthy]
        saturated[:, self.healthy] = (f <= self.lower + 1e-9 * span) | (f >= self.upper - 1e-9 * span)
        return AllocationResult(
            thrusts=thrusts.reshape(*lead, -1),
            requested=u.copy(),
            achieved=achieved.reshape(*lead, 4),
            saturated=saturated.reshape(*lead, -1),
            axes=self.axes,
            tolerance=self.tolerance,
            unconstrained=unconstrained.reshape(*lead, -1),
        )

    def thrusts(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(unconstrained, thrusts), each (M, N) (N), of finite wrench rows (M, 4): the arrays of :meth:`allocate`
        without its report, for a caller that checks its wrenches itself (the closed loop, once per period)."""
        target = rows if self._plain else self._target(rows)
        # (M, Nh): the exact / minimum-norm solution; einsum's own loop gives each row the same bits whatever M is
        # (a BLAS product's blocking depends on the batch size, so vehicle k of a batch would differ from it alone)
        f = np.einsum("mk,nk->mn", target, self._P)
        if self._plain:
            unconstrained = f.copy()
        else:
            unconstrained = np.tile(self.stuck, (rows.shape[0], 1))
            unconstrained[:, self.healthy] = f
        out = np.any((f < self._lower_tol) | (f > self._upper_tol), axis=1)
        if np.count_nonzero(out):
            if self.method == "lsq":
                f[out] = self._lsq(target[out])
            else:
                f[out] = self._rpi(target[out], f[out])
                if self.method == "rpi+lsq":
                    residual = np.abs(f[out] @ self._A.T - target[out]) / self._W
                    miss = np.flatnonzero(out)[np.any(residual > self.tolerance, axis=1)]
                    if miss.size:
                        f[miss] = self._lsq(target[miss])
        f = np.clip(f, self.lower, self.upper)
        if self._plain:
            return unconstrained, f
        thrusts = np.tile(self.stuck, (rows.shape[0], 1))
        thrusts[:, self.healthy] = f
        return unconstrained, thrusts

    def _target(self, rows: np.ndarray) -> np.ndarray:
        """The weighted wrench (M, k) the healthy rotors must make: allocated axes of u less the failed rotors'."""
        return (rows - self._offset)[:, self._axes] * self._W

    def _unconstrained(self, rows: np.ndarray) -> np.ndarray:
        """Step 1 of the module docstring: the exact / minimum-norm thrusts (M, Nh) of wrench rows (M, 4)."""
        return np.einsum("mk,nk->mn", self._target(rows), self._P)

    def _rpi(self, target: np.ndarray, f: np.ndarray) -> np.ndarray:
        """Redistributed pseudo-inverse on rows (M, k) whose first solution ``f`` (M, Nh) left the limits."""
        lower, upper, A = self.lower, self.upper, self._A
        free = np.ones_like(f, dtype=bool)
        fixed = np.zeros_like(f)
        for _ in range(f.shape[1]):
            over, under = free & (f > upper), free & (f < lower)
            hit = over | under
            if not np.any(hit):
                break
            fixed = np.where(over, upper, np.where(under, lower, fixed))
            free &= ~hit
            rest = target - np.where(free, 0.0, fixed) @ A.T  # (M, k) still to make
            solve = np.linalg.pinv(A[None, :, :] * free[:, None, :])  # (M, Nh, k): zero rows for fixed rotors
            f = np.where(free, np.einsum("mnk,mk->mn", solve, rest), fixed)
        return np.clip(f, lower, upper)

    def _lsq(self, target: np.ndarray) -> np.ndarray:
        """Bounded least squares, one :func:`scipy.optimize.lsq_linear` call per row of ``target`` (M, k)."""
        from scipy.optimize import lsq_linear

        out = np.empty((target.shape[0], self._A.shape[1]))
        for m, row in enumerate(target):
            sol = lsq_linear(self._A, row, bounds=(self.lower, self.upper), method="bvls", tol=1e-13)
            out[m] = sol.x
        return out


def _failed_mask(failed, n: int) -> np.ndarray:
    if failed is None:
        return np.zeros(n, dtype=bool)
    arr = np.asarray(failed)
    if arr.dtype == bool:
        if arr.shape != (n,):
            raise ValueError(f"failed must be {n} booleans (one per rotor) or rotor indices, got shape {arr.shape}")
        return arr.copy()
    idx = arr.astype(int).ravel()
    if arr.size and (not np.array_equal(idx, arr.ravel()) or np.any((idx < 0) | (idx >= n))):
        raise ValueError(f"failed rotor indices must be integers in 0..{n - 1}, got {failed!r}")
    mask = np.zeros(n, dtype=bool)
    mask[idx] = True
    return mask


def compare_methods(
    airframe: Airframe | str = "firefly",
    *,
    samples: int = 2000,
    seed: int = 0,
    spread: float = 0.6,
    failed: Sequence[int] | None = None,
) -> list[dict]:
    """Accuracy and cost of the allocation methods on random wrenches around hover.

    Wrenches ``u = [m g (1 + spread a), spread r_tau a']`` with a, a' uniform in [-1, 1] and r_tau the largest
    torque each axis can make at hover thrust, so that some are attainable and some not. For each method: the
    share of wrenches achieved exactly, the mean and worst wrench error norm in excess of the bounded-least-squares
    optimum (``lsq``), and the wall time (microseconds, this machine; never a test assertion) of a single-wrench
    call, median over the first 400 samples, split by whether the minimum-norm solution was within the limits,
    and per row of one batched call over all samples.
    """
    if isinstance(airframe, str):
        airframe = Airframe.preset(airframe)
    rng = np.random.default_rng(seed)
    B = airframe.effectiveness()
    reach = np.abs(B[1:]) @ np.full(airframe.n_rotors, airframe.hover_thrust / airframe.n_rotors)
    a = rng.uniform(-1.0, 1.0, (samples, 4))
    u = np.column_stack([airframe.hover_thrust * (1 + spread * a[:, 0]), spread * reach * a[:, 1:]])
    results = {}
    for method in METHODS:
        alloc = Allocator(airframe, failed=failed, method=method)
        start = time.perf_counter()
        batch = alloc.allocate(u)
        batch_us = (time.perf_counter() - start) / samples * 1e6
        times: dict[bool, list[float]] = {False: [], True: []}
        first = Allocator(airframe, failed=failed, method="rpi")
        for row in u[: min(samples, 400)]:
            f0 = first._unconstrained(row[None, :])
            key = bool(np.any((f0 < first.lower) | (f0 > first.upper)))
            start = time.perf_counter()
            alloc.allocate(row)
            times[key].append(time.perf_counter() - start)
        results[method] = (batch, times, batch_us)
    optimum = np.linalg.norm(results["lsq"][0].error, axis=1)
    rows = []
    for method, (batch, times, batch_us) in results.items():
        err = np.linalg.norm(batch.error, axis=1)
        excess = np.maximum(err - optimum, 0.0)
        rows.append({
            "airframe": airframe.name, "method": method, "samples": samples,
            "exact_share": float(np.mean(batch.exact)), "attainable_share": float(np.mean(results["lsq"][0].exact)),
            "mean_excess_error": float(excess.mean()), "max_excess_error": float(excess.max()),
            "us_per_call_within_limits": float(np.median(times[False])) * 1e6 if times[False] else float("nan"),
            "us_per_call_saturated": float(np.median(times[True])) * 1e6 if times[True] else float("nan"),
            "us_per_row_batched": batch_us,
        })  # fmt: skip
    return rows
