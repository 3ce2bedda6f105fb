"""The paper's geometric stacking rule (section IV.B, Fig. 7a), as a pure kernel.

"Particles are launched one by one from random positions over a flat bottom surface, they fall
vertically and topple off already formed piles until they reach a geometrically stable
position. [...] hard spheres without friction [...] the collisions are totally inelastic."

Implemented rule, for each disc in turn (radius r, x drawn uniformly across the periodic width):

1. It falls vertically until it first touches the floor (then it rests) or a placed disc j.
2. It rolls without friction around its single support j, downhill (away from the vertical
   through j), its centre on the circle of radius r + r_j about j, until either
   - it touches the floor: it rests (a frictionless floor holds a disc by itself);
   - it touches another disc k: it rests if the two frictionless contact forces can carry its
     weight (both non-negative in the force balance); otherwise it goes on rolling around k,
     downhill, leaving j (if that motion separates it from j; if not, it is wedged: it rests);
   - it reaches the equator of j (centre level with j's centre): it leaves j and falls
     vertically again (step 1).

No velocity is kept anywhere (totally inelastic), so the result depends on geometry only.
The box is periodic in x with period ``width_m`` and has a floor at y = 0. Contacts are
exact to rounding (~1e-15 m): discs touch and never overlap.
"""

from __future__ import annotations

import math

import numpy as np

from coupling.errors import NumericalError

_EPS_ANGLE = 1e-10   # rad: a contact at the current angle is the one being left, not a new one
_EPS_LEN = 1e-12     # relative length tolerance (times the diameter scale)


class _Pile:
    """Placed discs in a grid of square-ish cells at least d_max wide (neighbour search)."""

    def __init__(self, width_m: float, d_max_m: float):
        self.w = width_m
        self.ncol = max(3, int(width_m / d_max_m))
        self.hx = width_m / self.ncol
        self.hy = d_max_m
        self.cells: dict[tuple[int, int], list[int]] = {}
        self.col_top = [-1] * self.ncol       # highest occupied row of each column
        self.x: list[float] = []
        self.y: list[float] = []
        self.r: list[float] = []

    def col(self, x: float) -> int:
        return int(math.floor(x / self.hx)) % self.ncol

    def add(self, x: float, y: float, r: float) -> None:
        i = len(self.x)
        x = x % self.w
        self.x.append(x)
        self.y.append(y)
        self.r.append(r)
        c, row = self.col(x), int(y / self.hy)
        self.cells.setdefault((c, row), []).append(i)
        if row > self.col_top[c]:
            self.col_top[c] = row

    def near(self, x: float, y: float, reach_cells: int) -> list[int]:
        c0, r0 = self.col(x), int(math.floor(y / self.hy))
        out: list[int] = []
        for dc in range(-reach_cells, reach_cells + 1):
            c = (c0 + dc) % self.ncol
            for dr in range(-reach_cells, reach_cells + 1):
                lst = self.cells.get((c, r0 + dr))
                if lst:
                    out.extend(lst)
        return out

    def dx(self, a: float, b: float) -> float:
        """b - a across the periodic width, in [-w/2, w/2]."""
        d = b - a
        return d - self.w * round(d / self.w)

    def fall(self, x: float, y_start: float, r: float, exclude: int) -> tuple[float, int]:
        """Vertical fall of a disc (centre x, from height y_start): contact height and disc hit.

        Returns (y, k) with k = -1 for the floor.
        """
        best_y, best_k = r, -1           # the floor
        cols = [(self.col(x) + dc) % self.ncol for dc in (-1, 0, 1)]
        top = max(self.col_top[c] for c in cols)
        row = top if math.isinf(y_start) else min(top, int(math.floor(y_start / self.hy)) + 1)
        while row >= 0:
            # discs of this row have centres below (row+1) hy: their contact height is below
            # (row+1) hy + 2 r_max = (row+3) hy; nothing lower can beat a best above that.
            if best_y > (row + 3) * self.hy:
                break
            for c in cols:
                lst = self.cells.get((c, row))
                if not lst:
                    continue
                for k in lst:
                    if k == exclude:
                        continue
                    rho = r + self.r[k]
                    ddx = self.dx(x, self.x[k])
                    if abs(ddx) >= rho:
                        continue
                    yc = self.y[k] + math.sqrt(rho * rho - ddx * ddx)
                    if yc < y_start - _EPS_LEN * rho and yc > best_y:
                        best_y, best_k = yc, k
            row -= 1
        return best_y, best_k

    def roll(self, px: float, py: float, r: float, j: int, sign: int) -> tuple[str, float, float, int]:
        """Roll around support j from (px, py), downhill on the side ``sign``.

        Returns (event, x, y, k): event "floor" (rests on the floor), "disc" (touches disc k),
        or "free" (left j at its equator).
        """
        xj, yj = self.x[j], self.y[j]
        big_r = r + self.r[j]
        phi0 = math.atan2(self.dx(xj, px), py - yj)
        end = sign * 0.5 * math.pi
        best_phi, best_k = end, -2
        # floor: yj + R cos(phi) = r
        cf = (r - yj) / big_r
        if -1.0 <= cf <= 1.0:
            pf = sign * math.acos(cf)
            if sign * (pf - phi0) > _EPS_ANGLE and sign * (best_phi - pf) >= 0.0:
                best_phi, best_k = pf, -1
        for k in self.near(xj, yj, 2):
            if k == j:
                continue
            rho = r + self.r[k]
            kx = self.dx(xj, self.x[k])
            ky = self.y[k] - yj
            dist = math.hypot(kx, ky)
            if dist >= big_r + rho or dist <= abs(big_r - rho) or dist == 0.0:
                continue
            alpha = math.atan2(kx, ky)
            cg = (big_r * big_r + dist * dist - rho * rho) / (2.0 * big_r * dist)
            gamma = math.acos(max(-1.0, min(1.0, cg)))
            for phi in (alpha - gamma, alpha + gamma):
                phi = (phi + math.pi) % (2.0 * math.pi) - math.pi
                if sign * (phi - phi0) > _EPS_ANGLE and sign * (best_phi - phi) > 0.0:
                    best_phi, best_k = phi, k
        x = xj + big_r * math.sin(best_phi)
        y = yj + big_r * math.cos(best_phi)
        if best_k == -1:
            return "floor", x, r, -1
        if best_k == -2:
            return "free", x, y, -1
        return "disc", x, y, best_k


def _two_contacts_hold(ax: float, ay: float, bx: float, by: float) -> bool:
    """Can frictionless contacts along a = (ax, ay) and b (from support to centre) hold gravity?

    Solves f_a a/|a| + f_b b/|b| = (0, 1) and asks f_a >= 0 and f_b >= 0 (Cramer's rule; the
    norms only scale the forces, not their signs).
    """
    det = ax * by - bx * ay
    if det == 0.0:
        return False
    return -bx / det >= 0.0 and ax / det >= 0.0


def geometric_deposition(diameters_m: np.ndarray, width_m: float, rng: np.random.Generator,
                         fill_height_m: float | None = None,
                         max_moves: int = 10_000) -> tuple[np.ndarray, np.ndarray, int]:
    """Stack discs one by one with the paper's rule (see module docstring).

    Parameters
    ----------
    diameters_m : diameters of the discs, dropped in this order [m].
    width_m : periodic box width [m] (at least 3 largest diameters).
    rng : random generator for the drop positions and the side of toppling from a summit.
    fill_height_m : stop once every column of the pile (columns at least d_max wide) is
        covered above this height (disc tops); None: drop all discs.

    Returns
    -------
    x (in [0, width)), y of the centres [m] of the discs dropped, and how many were dropped
    (the first n of ``diameters_m``).
    """
    d = np.asarray(diameters_m, dtype=float)
    if d.size == 0:
        return np.zeros(0), np.zeros(0), 0
    d_max = float(d.max())
    if width_m < 3.0 * d_max:
        raise ValueError(f"geometric_deposition: width {width_m} m below 3 largest diameters")
    pile = _Pile(width_m, d_max)
    col_surface = [0.0] * pile.ncol
    drops = rng.uniform(0.0, width_m, d.size)
    sides = rng.integers(0, 2, d.size) * 2 - 1
    n = d.size
    for i in range(d.size):
        r = 0.5 * float(d[i])
        x, y = float(drops[i]), math.inf
        support, other = -1, -1
        state = "fall"
        for _ in range(max_moves):
            if state == "fall":
                y, k = pile.fall(x, y, r, exclude=other)
                if k < 0:
                    state = "rest"
                    break
                support, other = k, -1
                ddx = pile.dx(pile.x[k], x)
                sign = int(sides[i]) if ddx == 0.0 else (1 if ddx > 0 else -1)
                state = "roll"
            else:
                event, x, y, k = pile.roll(x, y, r, support, sign)
                if event == "floor":
                    state = "rest"
                    break
                if event == "free":
                    state, other = "fall", support
                    continue
                # touching support and k: at rest if their two contact forces, along the
                # normals n = (P - c)/|P - c|, can carry the weight with both >= 0
                a = pile.dx(x, pile.x[support])
                b = pile.dx(x, pile.x[k])
                if _two_contacts_hold(-a, y - pile.y[support], -b, y - pile.y[k]):
                    state = "rest"
                    break
                # both on one side: go on around k, downhill, if that separates from the old
                # support (its tangent t satisfies t.(P - x_support) > 0); else wedged: rest.
                sign = 1 if b < 0 else -1
                tx, ty = -b, y - pile.y[k]          # P - x_k (periodic)
                norm = math.hypot(tx, ty)
                tan_x, tan_y = sign * ty / norm, -sign * tx / norm
                if tan_x * (-a) + tan_y * (y - pile.y[support]) <= 0.0:
                    state = "rest"
                    break
                other, support = support, k
        if state != "rest":
            raise NumericalError(f"geometric_deposition: disc {i} found no stable position "
                                 f"after {max_moves} moves")
        pile.add(x, y, r)
        c = pile.col(x % width_m)
        col_surface[c] = max(col_surface[c], y + r)
        if fill_height_m is not None and i % 256 == 255 and min(col_surface) >= fill_height_m:
            n = i + 1
            break
    else:
        n = d.size
    return np.array(pile.x), np.array(pile.y), n
