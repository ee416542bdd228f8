"""Controllability of an airframe at hover, healthy or with rotors lost: the available control authority index.

Du, Quan, Yang and Cai (2015), "Controllability analysis for multirotor helicopter rotor degradation and failure",
J. Guidance Control Dyn. 38(5), define the attainable wrench set of the rotors

    Omega = { B f : f_i in [f_min_i, f_max_i] }                           (a zonotope in R^4)

with B the 4 x N effectiveness matrix (:meth:`~quadsim.physics.airframe.Airframe.effectiveness`) and a failed rotor's
interval [0, 0] (a degraded one's [f_min, eta f_max]), and the available control authority index (ACAI)

    rho(G, dOmega) = +min { ||G - F|| : F in dOmega }   if G in Omega,   negative otherwise,

the signed distance (N, N m mixed, as in the paper) from the hover wrench G = [m g, 0, 0, 0] to the boundary of
Omega. Their Theorem: the hover linearisation x_dot = A x + B_lin (u - G), u in Omega (altitude and attitude, with
their rates), is controllable iff rank C(A, B_lin B) = 8 (which holds iff rank B = 4) and rho > 0. Without yaw
(``yaw=False``) the same in R^3 for [T, tau_x, tau_y] and 6 states: can the vehicle hold its altitude and attitude
if it lets its yaw go?

How rho is computed (:func:`acai`, the paper's algorithm): Omega = c + sum_i [-1/2, 1/2] w_i b_i with centre
c = B (f_min + f_max) / 2, widths w_i = f_max_i - f_min_i and columns b_i. Every facet of a zonotope in R^d is
parallel to d - 1 linearly independent generators; for each such choice the unit normal xi (generalised cross
product) gives the two supporting hyperplanes xi^T (u - c) = +-d(xi), d(xi) = 1/2 sum_i w_i |xi^T b_i|, and

    rho = min over the choices of  d(xi) - |xi^T (G - c)|.

Inside Omega this is exactly the distance to the boundary (a convex polytope is the intersection of its facets'
half-spaces); outside it is negative (the largest violation of a facet plane, a lower bound on the Euclidean
distance's magnitude: the sign is what decides). When rank B < d, Omega is flat: the normals of its hull are
added with d = 0, so rho <= 0 (0 exactly when G lies in the flat set, as for a quad that must stop the rotor
opposite to a lost one). :func:`acai_hull` computes the same number from :class:`scipy.spatial.ConvexHull` of the
2^N vertices (N <= 12), a cross-check (``tests/test_controllability.py``).

Published results the table reproduces (:func:`airframes_table`): every quadrotor loses full control (rho <= 0
with yaw) after any single rotor loss; the hexacopter with alternating spins P N P N P N is not controllable after
any single rotor loss (Du et al. 2015, rho = 0: it can still hover, but with no margin), while P P N N P N
(Schneider et al. 2012) stays controllable after the loss of some rotors (four of the six here: 1 to 4, not 5 or
6; McKay, Niemiec and Gandhi, "An analysis of classical and alternate hexacopter configurations with single rotor
failure", RPI, find the same four of six, and that the classical hexacopter trims in hover only by stopping the
rotor opposite the failed one, which is where its rho = 0 comes from). Mueller and D'Andrea (2014) fly a quad
that has lost a rotor by giving up yaw and spinning (relaxed hover); the static index without yaw is 0 for the
plus and X quads: the rotor opposite the lost one must stop (f = 0 is on the boundary), so there is no static
margin, which is why their vehicle spins.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from quadsim.physics.airframe import AIRFRAME_PRESETS, Airframe

__all__ = [
    "ControllabilityResult",
    "acai",
    "acai_hull",
    "acai_table",
    "airframes_table",
    "analyse",
    "attainable_set",
]

#: |rho| below this share of m g counts as 0 (on the boundary).
ZERO_TOLERANCE = 1e-9
#: Largest rotor count for :func:`acai_hull` (2^N vertices).
HULL_MAX_ROTORS = 12


def attainable_set(
    airframe: Airframe,
    *,
    failed: Sequence[int] = (),
    efficiency: Sequence[float] | np.ndarray | None = None,
    yaw: bool = True,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(B, f_min, f_max, G)`` of the attainable wrench set: B (d x N), thrust bounds (N,) (N), hover point (d,).

    ``failed`` rotor indices (0-based) get [0, 0]; ``efficiency`` (N,) in [0, 1] scales f_max (Du et al.'s eta);
    ``yaw=False`` keeps the rows [T, tau_x, tau_y] (d = 3).
    """
    n = airframe.n_rotors
    lower, upper = airframe.thrust_min.copy(), airframe.thrust_max.copy()
    if efficiency is not None:
        eta = np.asarray(efficiency, dtype=float)
        if eta.shape != (n,) or not np.all((eta >= 0) & (eta <= 1)):
            raise ValueError(f"efficiency must be {n} numbers in [0, 1], got {efficiency!r}")
        upper = np.maximum(lower, eta * upper)
    for i in failed:
        if not 0 <= int(i) < n:
            raise ValueError(f"failed rotor indices must be in 0..{n - 1}, got {i!r}")
        lower[int(i)] = upper[int(i)] = 0.0
    rows = slice(None) if yaw else slice(0, 3)
    return airframe.effectiveness()[rows], lower, upper, airframe.hover_wrench[rows]


def _normals(vectors: np.ndarray) -> np.ndarray:
    """Unit normals (K, d) of K sets of d - 1 vectors (K, d, d - 1) by the generalised cross product; rows of
    zeros where the vectors are dependent."""
    k, d, _ = vectors.shape
    cof = np.empty((k, d))
    for row in range(d):
        minor = np.delete(vectors, row, axis=1)
        cof[:, row] = (-1) ** row * (np.linalg.det(minor) if d > 1 else 1.0)
    norm = np.linalg.norm(cof, axis=1)
    scale = np.prod(np.linalg.norm(vectors, axis=1), axis=1)
    ok = norm > 1e-12 * np.maximum(scale, 1e-300)
    out = np.zeros_like(cof)
    out[ok] = cof[ok] / norm[ok, None]
    return out


def acai(B: np.ndarray, lower: np.ndarray, upper: np.ndarray, point: np.ndarray) -> float:
    """Signed distance rho from ``point`` (d,) to the boundary of Omega = {B f : lower <= f <= upper} (module
    docstring; Du et al. 2015's algorithm): > 0 inside, 0 on the boundary (or a flat Omega through it), < 0 outside.

    Parameters
    ----------
    B
        (d, N) effectiveness rows (d = 4 with yaw, 3 without).
    lower, upper
        (N,) thrust bounds (N); equal bounds drop that rotor's generator.
    point
        (d,) the wrench to test (the hover wrench G).
    """
    B = np.asarray(B, dtype=float)
    d = B.shape[0]
    width = np.asarray(upper, dtype=float) - np.asarray(lower, dtype=float)
    centre = B @ ((np.asarray(upper) + np.asarray(lower)) / 2)
    offset = np.asarray(point, dtype=float) - centre
    active = np.flatnonzero(width > 0)
    gens = B[:, active] * width[active]  # generators w_i b_i
    normals = np.zeros((0, d))
    if active.size >= d - 1:
        combos = np.array(list(itertools.combinations(range(active.size), d - 1)), dtype=int)
        normals = _normals(np.moveaxis(gens[:, combos], 0, 1))  # (K, d, d-1)
        normals = normals[np.any(normals != 0, axis=1)]
    # Directions across a flat Omega (rank < d): the null space of the generators.
    u_, s_, _ = np.linalg.svd(gens if gens.size else np.zeros((d, 1)), full_matrices=True)
    rank = int(np.sum(s_ > 1e-12 * max(float(s_.max(initial=0.0)), 1e-300)))
    flat = u_[:, rank:].T
    normals = np.vstack([normals, flat])
    support = 0.5 * np.abs(normals @ gens).sum(axis=1)
    margins = support - np.abs(normals @ offset)
    return float(margins.min())


def acai_hull(B: np.ndarray, lower: np.ndarray, upper: np.ndarray, point: np.ndarray) -> float:
    """rho of :func:`acai` from the convex hull (:class:`scipy.spatial.ConvexHull`) of Omega's 2^N vertices: the
    smallest signed distance from ``point`` to a hull facet plane. Needs a full-dimensional Omega and N <= 12."""
    from scipy.spatial import ConvexHull, QhullError

    B = np.asarray(B, dtype=float)
    active = np.flatnonzero(np.asarray(upper) > np.asarray(lower))
    if active.size > HULL_MAX_ROTORS:
        raise ValueError(f"acai_hull enumerates 2^N vertices: N must be <= {HULL_MAX_ROTORS}, got {active.size}")
    corners = np.array(list(itertools.product((0, 1), repeat=active.size)), dtype=float)
    f = np.tile(np.asarray(lower, dtype=float), (corners.shape[0], 1))
    f[:, active] = np.where(corners > 0, np.asarray(upper)[active], np.asarray(lower)[active])
    try:
        hull = ConvexHull(f @ B.T)
    except QhullError as exc:
        raise ValueError(f"the attainable set is not full-dimensional in R^{B.shape[0]}: {exc}") from None
    normals, offsets = hull.equations[:, :-1], hull.equations[:, -1]
    return float(np.min(-(normals @ np.asarray(point, dtype=float) + offsets)))


@dataclass(frozen=True)
class ControllabilityResult:
    """The hover controllability of one airframe with some rotors lost.

    Attributes
    ----------
    airframe
        Airframe name.
    failed
        Lost rotors (0-based indices).
    yaw
        Whether yaw is controlled (d = 4) or given up (d = 3: [T, tau_x, tau_y]).
    acai
        rho (N, N m): > 0 the hover wrench is inside the attainable set with that margin.
    rank
        Rank of the healthy rotors' effectiveness rows.
    controllable
        rank C(A, B_lin B) = 2 d (full) and rho > 0 (Du et al. 2015, Theorem).
    """

    airframe: str
    failed: tuple[int, ...]
    yaw: bool
    acai: float
    rank: int
    controllable: bool


def _hover_linearisation(airframe: Airframe, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(A, B_lin B) of Du et al.'s hover linearisation: states (altitude, attitude) and their rates."""
    d = B.shape[0]
    J = np.zeros((4, 4))
    J[0, 0] = airframe.mass
    J[1:, 1:] = airframe.inertia_matrix
    Jd = J[:d, :d]
    A = np.zeros((2 * d, 2 * d))
    A[:d, d:] = np.eye(d)
    B_lin = np.vstack([np.zeros((d, d)), np.linalg.inv(Jd)])
    return A, B_lin @ B


def analyse(
    airframe: Airframe | str,
    *,
    failed: Sequence[int] = (),
    yaw: bool = True,
    efficiency: Sequence[float] | np.ndarray | None = None,
) -> ControllabilityResult:
    """The hover controllability of ``airframe`` with rotors ``failed`` (0-based) lost (module docstring)."""
    if isinstance(airframe, str):
        airframe = Airframe.preset(airframe)
    B, lower, upper, G = attainable_set(airframe, failed=failed, efficiency=efficiency, yaw=yaw)
    rho = acai(B, lower, upper, G)
    if abs(rho) <= ZERO_TOLERANCE * airframe.hover_thrust:
        rho = 0.0
    live = B[:, upper > lower]
    A, Bc = _hover_linearisation(airframe, live)
    blocks = [Bc]
    for _ in range(A.shape[0] - 1):
        blocks.append(A @ blocks[-1])
    full = np.linalg.matrix_rank(np.hstack(blocks)) == A.shape[0] if live.size else False
    return ControllabilityResult(
        airframe=airframe.name,
        failed=tuple(int(i) for i in failed),
        yaw=yaw,
        acai=rho,
        rank=int(np.linalg.matrix_rank(live)) if live.size else 0,
        controllable=bool(full and rho > 0),
    )


def acai_table(names: Sequence[str] | None = None) -> list[tuple[ControllabilityResult, ControllabilityResult]]:
    """(with yaw, without yaw) results of every preset (or ``names``), healthy and after each single rotor loss."""
    rows = []
    for name in names or AIRFRAME_PRESETS:
        airframe = Airframe.preset(name)
        for failed in [(), *((i,) for i in range(airframe.n_rotors))]:
            rows.append((analyse(airframe, failed=failed), analyse(airframe, failed=failed, yaw=False)))
    return rows


def airframes_table(names: Sequence[str] | None = None) -> str:
    """The text table of ``quadsim airframes``: per preset, the ACAI (N, N m) with and without yaw, healthy and
    after each single rotor loss, and whether the hover is controllable (``yes``/``no``)."""
    header = f"{'airframe':<20} {'rotors':<7} {'lost':<6} {'ACAI':>11} {'ctrl':<4}  {'ACAI no yaw':>11} {'ctrl':<4}"
    lines = [header, "-" * len(header)]
    for with_yaw, no_yaw in acai_table(names):
        airframe = Airframe.preset(with_yaw.airframe)
        spins = "".join("P" if s > 0 else "N" for s in airframe.rotor_spins)
        lost = "none" if not with_yaw.failed else ",".join(str(i + 1) for i in with_yaw.failed)
        lines.append(
            f"{with_yaw.airframe:<20} {spins:<7} {lost:<6} {with_yaw.acai:>11.4g} "
            f"{'yes' if with_yaw.controllable else 'no':<4}  {no_yaw.acai:>11.4g} "
            f"{'yes' if no_yaw.controllable else 'no':<4}"
        )
    lines.append("")
    lines.append(
        "ACAI: signed distance from the hover wrench [m g, 0, 0, 0] to the boundary of the attainable wrench set "
        "(Du, Quan, Yang and Cai 2015), N and N m; rotors numbered from 1; P = counter-clockwise seen from above."
    )
    return "\n".join(lines)
