r"""Terrain that remembers: a sparse height grid with loading history, ruts, multipass and bulldozing.

A :class:`DeformableTerrain` (constant, like every Simulator table) lays a regular grid of square
cells of side Δ (``cell``, m) over a *base* terrain (flat, slope, rough or a height map:
:mod:`rover_sim.terrain`).  Cell (i, j) has its centre at (x, y) = (i Δ, j Δ) and carries, in a
:class:`TerrainData` (mutable, one per run, held by the simulator's data):

    dh    surface offset from the base surface, m       (< 0 in a rut, > 0 on a berm)
    z_u   deepest pressed depth below the base surface, m   (the loading history, Wong's z_u)
    p_max largest normal pressure the cell carried, Pa   (p_u = k z_uⁿ of the law's soil)
    V_c   soil volume lost to compaction in its column, m³
    j     accumulated shear displacement, m: the rim's slip speed |(v_t, v_l)| at C times the
          time the cell spends under a wheel's rim (within J_CONTACT of it), summed over wheels

Storage (as Chrono's SCM keeps only modified nodes, Tasora et al.): only touched cells exist.
Cells live in tiles of 16 × 16 allocated on first touch, found through a hash map from the tile's
coordinates — memory grows with the cells driven over and the cost of a step with the cells under
the wheels, never with the map's extent (``benchmarks/bench_terrain.py``).  The map is an
open-addressing table in two arrays (Fibonacci hashing, linear probing, at most a quarter full):
Numba's typed ``Dict`` costs 5 µs per call to pass and ~70 ns per lookup (measured here), more than
the whole write-back of a wheel.
Outside ``extent`` the terrain is the rigid base.

Per step, around the compiled step (:mod:`rover_sim.simulator`):

1. **Read** (:func:`_sample`, before the step).  Each wheel takes the surface from the deformed
   grid just outside its contact patch, at the entry point x_f = √(2 r z − z²) (z the wheel's last
   sinkage) plus one cell, ahead of and behind the centre along the rolling direction t, at three
   points across the width (−b/3, 0, b/3), bilinear in the cells; the side whose surface is higher
   is the one the wheel moves into (the other is its own rut).  The wheel's surface height is the
   base height under its centre plus that offset, so its sinkage z (DESIGN §3) is measured from
   the deformed surface ahead (the rut floor for a wheel in another wheel's track), and the law
   receives the history there: z_r = max(0, −dh) the depth of that surface below the base and z_u.
2. **Law** (:mod:`contact_laws.bekker`, :mod:`contact_laws.elastoplastic`): soil loaded before
   responds along Wong's unloading/reloading line until its previous pressure is exceeded
   (Wong, *Theory of Ground Vehicles*, §2.4, repetitive loading; Wong, Garber & Preston-Thomas
   1984, Proc. IMechE 198D):

       p = p_u − k_u (z_u − D),   k_u = k_0 + A_u z_u,   p_u = k z_uⁿ      for D ≤ z_u
       p = k Dⁿ                                                           for D > z_u

   with D the depth below the base surface and k = k_c/b + k_φ.
3. **Write back** (:func:`_press`, after the step).  Every wheel in contact writes its patch: a
   cell whose centre lies under the rim (|along| ≤ r, |across| ≤ b/2 in the contact frame) and
   whose surface is above the rim there is pressed.  With D = depth of the rim below the base at
   the cell (the cell's surface point S in the wheel's plane: a = (S − C)·t, e = (S − C)·n; the
   rim is r − √(r² − a²) above C along n, and S is lowered vertically by (e − that)/n_z; the base
   as the plane tangent under the wheel):

       z_u ← max(z_u, D),   p_max ← max(p_max, k z_uⁿ),
       dh  ← min(dh, max(−D, δ_e − z_u)),   δ_e = p_u / k_u   (the elastic rebound after the wheel)

   The volume the surface lost, ΔV = Δ² (dh_old − dh_new), is the plastic volume.  A fraction κ
   (``flow_fraction``) of it is **bulldozed**, the rest compacts the column (V_c += (1 − κ) ΔV):
   the displaced κ ΔV is shared equally among the cells of the two rims (a band two cells wide
   beside the patch, |along| ≤ r) and, for a skidding wheel (s < 0) or one pushed sideways, also
   the band ahead of the patch (as Chrono's SCM moves it to the patch's boundary, flow factor 1 in
   its demos).  Then the rims **avalanche** (Chrono's erosion step): for every pair of neighbouring
   cells (4-neighbours) of the wheel's neighbourhood not under any wheel, if the surface step
   exceeds Δ tan α (α the angle of repose, ``repose_angle_deg``, default the soil's friction
   angle: the two agree for clean dry sand, Atwood-Stone & McEwen 2013, GRL 40, 2929: Martian dune
   slip faces 30–34°), a quarter of the excess moves downhill, ``avalanche_iterations`` sweeps.

   **Mass balance**, kept to round-off by construction (each transfer moves a volume from one cell
   to another): Σ_cells Δ² dh + Σ_cells V_c = 0, with the compacted column's density raised by
   V_c/(Δ² H_c) × ρ (H_c the compaction depth) — :meth:`TerrainData.volume_balance`.

The touched cells and snapshots go into the trace (``terrain_*`` channels, :mod:`rover_sim.trace`);
``[terrain] from_trace`` continues a run on the terrain another run left, bit for bit.

Limits (our choices): the base is taken as the plane tangent under the wheel for the rim
geometry, and a cell is lowered vertically to the rim (the rim's circle in the wheel's own plane
(t, n): the drop to it is its distance along n over n_z); body contact
(:mod:`rover_sim.body_contact`) and the laws without soil see the base surface and the rut
geometry only; the cells keep their shear displacement j, but no law reads it back yet
(``bekker``'s shear_state keeps its own per wheel).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from contact_laws._jit import njit

from ._fk import N_FLOAT, N_INT, fk_placements
from .terrain import Terrain

TILE = 16                       # cells per tile side
PUSH_MIN_SPEED = 5e-3           # m/s: slower than this a skidding wheel bulldozes no soil ahead
SPREAD = 1                      # cells beyond the rims that the avalanche reaches (Chrono SCM's
#                                 "erosion propagations" grow its domain likewise, 6–10 in its demos)
_OFF = 1 << 30                  # tile coordinates are offset so the key packs two non-negative ints
# fields of a tile in the pool P[slot, field, a, c]
F_DH, F_ZU, F_PM, F_VC, F_J, F_TOUCH, F_STAMP = range(7)
N_FIELDS = 7
N_VALS = 5                      # the stored values of a cell: dh, z_u, p_max, V_c, j
J_CONTACT = 1e-4                # m: a cell within this of the rim is in contact (sheared)
# per-wheel input row of the write kernel
(W_CX, W_CY, W_CZ, W_TX, W_TY, W_LX, W_LY, W_R, W_B, W_H0, W_GX, W_GY, W_K, W_N, W_ON, W_PUSH,
 W_DIR, W_TZ, W_NX, W_NY, W_NZ, W_VS) = range(22)
N_W = 22
# constant parameters of the kernels
P_CELL, P_X0, P_X1, P_Y0, P_Y1, P_KAPPA, P_TANA, P_K0, P_AU, P_ITER, P_HC, P_EVERY, P_H = range(13)
N_P = 13
# statistics the write kernel accumulates (TerrainData.stats)
S_PLASTIC, S_MOVED, S_COMPACT, S_PRESSED, S_HMAX = range(5)
N_S = 5


class TerrainSpecError(ValueError):
    """Bad deformable-terrain input: one line naming the field."""


def check_grid(cell: float, extent) -> None:
    """The grid's checks, for the terrain and the scenario alike: Δ > 0, extent [x0, x1, y0, y1]
    with x1 > x0, y1 > y0, and cell indices that fit the tile hash (< 2^32 from the origin).
    Raises :class:`TerrainSpecError` ``"terrain.<field>: <problem>"``."""
    if not (cell > 0.0 and math.isfinite(cell)):
        raise TerrainSpecError(f"terrain.cell: must be > 0, got {cell!r}")
    e = tuple(extent)
    if len(e) != 4 or not (e[1] > e[0] and e[3] > e[2]):
        raise TerrainSpecError(f"terrain.extent: must be [x0, x1, y0, y1] with x1 > x0 and "
                               f"y1 > y0, got {list(e)}")
    if max(map(abs, e)) / cell > 2.0 ** 32:
        raise TerrainSpecError(f"terrain.extent: more than 2^32 cells of {cell:g} m from the origin")


@njit(inline=True)
def _key(ti, tj):
    return (ti + _OFF) * (1 << 32) + (tj + _OFF)


@njit(inline=True)
def _hash(k, mask):
    """Fibonacci hashing of a tile key into the table (the low bits of the product, so the same
    with 64-bit wrap-around compiled and with Python's integers interpreted)."""
    k = int(k)            # a NumPy scalar (interpreted) would overflow instead of wrapping
    return ((k ^ (k >> 29)) * 0x9E3779B97F4A7C15) & mask


@njit(inline=True)
def _find(hk, hv, k):
    """The pool slot of tile key k, -1 if the tile does not exist (open addressing, linear
    probing; ``hk`` holds -1 in empty entries)."""
    mask = hk.shape[0] - 1
    e = _hash(k, mask)
    while True:
        x = hk[e]
        if x == k:
            return hv[e]
        if x == -1:
            return -1
        e = (e + 1) & mask


@njit
def _slot(hk, hv, P, count, i, j, create):
    """The pool slot of the tile holding cell (i, j); a new (zeroed) tile if ``create`` and room
    is left (-1 otherwise).  Returns (slot, count).  The table has ≥ 4 entries per pool slot, so
    it is at most a quarter full."""
    k = _key(i >> 4, j >> 4)
    mask = hk.shape[0] - 1
    e = _hash(k, mask)
    while True:
        x = hk[e]
        if x == k:
            return hv[e], count
        if x == -1:
            break
        e = (e + 1) & mask
    if not create or count >= P.shape[0]:
        return -1, count
    hk[e], hv[e] = k, count
    return count, count + 1


@njit
def _rehash(hk_old, hv_old, hk, hv):
    """Insert every entry of the old table into a new, larger, empty one."""
    mask = hk.shape[0] - 1
    for m in range(hk_old.shape[0]):
        k = hk_old[m]
        if k != -1:
            e = _hash(k, mask)
            while hk[e] != -1:
                e = (e + 1) & mask
            hk[e], hv[e] = k, hv_old[m]


@njit(inline=True)
def _get(hk, hv, P, i, j, f):
    s = _find(hk, hv, _key(i >> 4, j >> 4))
    if s < 0:
        return 0.0
    return P[s, f, i & 15, j & 15]


@njit(inline=True)
def _bilinear2(hk, hv, P, x, y, cell):
    """(dh, z_u) at (x, y), bilinear in the four cells around it (0 where no tile exists)."""
    u, w = x / cell, y / cell
    fi, fj = math.floor(u), math.floor(w)
    a, c = u - fi, w - fj
    i0, j0 = int(fi), int(fj)
    dh = zu = 0.0
    for di in range(2):
        for dj in range(2):
            i, j = i0 + di, j0 + dj
            s = _find(hk, hv, _key(i >> 4, j >> 4))
            if s >= 0:
                wgt = (a if di else 1.0 - a) * (c if dj else 1.0 - c)
                dh += wgt * P[s, F_DH, i & 15, j & 15]
                zu += wgt * P[s, F_ZU, i & 15, j & 15]
    return dh, zu


@njit
def surface(q, ti, tf, plane, hk, hv, P, prm, r, b, z_prev, O, ax, n_b, H_b, n_w, H_w):
    """Step 1 (module docstring) in one call on a plane base (``plane`` = z0, g_x, g_y, n): wheel
    centres and axes from q (:func:`wheel_frames`), the base surface under each centre, then
    :func:`_sample` (another base: the simulator asks it in Python between the two)."""
    wheel_frames(q, ti, tf, O, ax)
    for i in range(O.shape[0]):
        H_b[i] = plane[0] + plane[1] * O[i, 0] + plane[2] * O[i, 1]
        n_b[i, 0], n_b[i, 1], n_b[i, 2] = plane[3], plane[4], plane[5]
    _sample(hk, hv, P, prm, O, ax, r, b, z_prev, n_b, H_b, n_w, H_w)


@njit
def _sample(hk, hv, P, prm, O, ax, r, b, z_prev, n_b, H_b, n_w, H_w):
    """Step 1 of the module docstring: per wheel, n_w[i] = (n_base, z_r, z_u), H_w[i] = base
    height under the centre + the deformed offset ahead."""
    cell = prm[P_CELL]
    for i in range(O.shape[0]):
        nx, ny, nz = n_b[i, 0], n_b[i, 1], n_b[i, 2]
        # rolling direction t = unit(a × n) projected on the ground, and across l = n × t
        tx, ty = ax[i, 1] * nz - ax[i, 2] * ny, ax[i, 2] * nx - ax[i, 0] * nz
        nt = math.sqrt(tx * tx + ty * ty)
        if nt > 1e-9:
            tx, ty = tx / nt, ty / nt
        else:
            tx, ty = 1.0, 0.0
        lx, ly = -ty, tx
        z = min(max(z_prev[i], 0.0), r[i])
        d = min(math.sqrt(max(2.0 * r[i] * z - z * z, 0.0)), r[i]) + 1.5 * cell
        best_h, best_u = -1e300, 0.0
        for side in (1.0, -1.0):
            hs = us = 0.0
            for k in range(3):
                e = (k - 1) * b[i] / 3.0
                x = O[i, 0] + side * d * tx + e * lx
                y = O[i, 1] + side * d * ty + e * ly
                if x < prm[P_X0] or x > prm[P_X1] or y < prm[P_Y0] or y > prm[P_Y1]:
                    continue
                dh, zu = _bilinear2(hk, hv, P, x, y, cell)
                hs += dh
                us += zu
            if hs > best_h:
                best_h, best_u = hs, us
        h_ref, zu = best_h / 3.0, best_u / 3.0
        n_w[i, 0], n_w[i, 1], n_w[i, 2] = nx, ny, nz
        n_w[i, 3] = -h_ref if h_ref < 0.0 else 0.0
        n_w[i, 4] = zu if zu > 0.0 else 0.0
        H_w[i] = H_b[i] + h_ref


@njit(inline=True)
def _rebound(zu, k, n, k0, A_u):
    """δ_e = p_u / k_u, the elastic recovery of soil pressed to z_u (Wong's unloading line)."""
    ku = k0 + A_u * zu
    if zu <= 0.0 or ku <= 0.0:
        return 0.0
    return min(k * zu ** n / ku, zu)


@njit(inline=True)
def _half_length(wh, w, cell, h_max):
    """x_l: how far along t the rim can be below the surface, √(2 r (D₀ + h_max)) + Δ ≤ r + Δ
    (D₀ the depth of the lowest rim point below the base, h_max the highest berm so far)."""
    r = wh[w, W_R]
    d = wh[w, W_H0] - wh[w, W_CZ] + h_max
    if d <= 0.0:
        return cell
    return min(math.sqrt(min(2.0 * r * d, r * r)), r) + cell


@njit(inline=True)
def _box(wh, w, cell, ring, x_l):
    """Cell index range (i_lo, i_hi, j_lo, j_hi) covering wheel w's patch, rims and band ahead:
    the world box of the rectangle |along| ≤ x_l + 2 ring, |across| ≤ b/2 + ring + SPREAD Δ (the
    margins let the avalanche reach the rut's walls just behind the patch and spread the rims)."""
    A_ = x_l + 2.0 * ring
    B_ = wh[w, W_B] / 2.0 + ring + SPREAD * cell
    ex = abs(wh[w, W_TX]) * A_ + abs(wh[w, W_LX]) * B_
    ey = abs(wh[w, W_TY]) * A_ + abs(wh[w, W_LY]) * B_
    return (int(math.floor((wh[w, W_CX] - ex) / cell)), int(math.ceil((wh[w, W_CX] + ex) / cell)),
            int(math.floor((wh[w, W_CY] - ey) / cell)), int(math.ceil((wh[w, W_CY] + ey) / cell)))


@njit
def _local(hk, hv, P, count, i_lo, i_hi, j_lo, j_hi, loc):
    """loc[ti − ti0, tj − tj0] = the slot of every tile over the box, made if missing; returns the
    count, or -1 - count when the pool is full."""
    ti0, tj0 = i_lo >> 4, j_lo >> 4
    for ti in range(ti0, (i_hi >> 4) + 1):
        for tj in range(tj0, (j_hi >> 4) + 1):
            s, count = _slot(hk, hv, P, count, ti * TILE, tj * TILE, True)
            if s < 0:
                return -1 - count
            loc[ti - ti0, tj - tj0] = s
    return count


@njit
def _press(hk, hv, P, count, prm, stamp, stats, wh, loc, xl, dep):
    """Step 3 of the module docstring for every wheel row of ``wh`` (layout W_*); returns the new
    tile count, or -1 - count when the pool is full (the caller grows it, then calls again:
    the tiles are made before any cell changes)."""
    cell = prm[P_CELL]
    A = cell * cell
    kappa = prm[P_KAPPA]
    k0, A_u = prm[P_K0], prm[P_AU]
    x0, x1, y0, y1 = prm[P_X0], prm[P_X1], prm[P_Y0], prm[P_Y1]
    ring = 2.0 * cell
    nw = wh.shape[0]
    # workspace (TerrainData): loc (nw, 8, 8) each wheel's tile slots, xl (nw,) its half-length
    # x_l, dep (128², 3) a wheel's deposit cells (slot, a, c): a box spans at most 8 × 16 cells
    plastic = moved = compact = pressed = 0.0
    for w in range(nw):
        if wh[w, W_ON] != 0.0:
            xl[w] = _half_length(wh, w, cell, stats[S_HMAX])
            i_lo, i_hi, j_lo, j_hi = _box(wh, w, cell, ring, xl[w])
            if (i_hi >> 4) - (i_lo >> 4) >= 8 or (j_hi >> 4) - (j_lo >> 4) >= 8:
                return -(1 << 40)          # a wheel larger than 8 tiles: cell too small
            count = _local(hk, hv, P, count, i_lo, i_hi, j_lo, j_hi, loc[w])
            if count < 0:
                return count
    for w in range(nw):
        if wh[w, W_ON] == 0.0:
            continue
        Cx, Cy, Cz = wh[w, W_CX], wh[w, W_CY], wh[w, W_CZ]
        tx, ty, lx, ly = wh[w, W_TX], wh[w, W_TY], wh[w, W_LX], wh[w, W_LY]
        tz, nx, ny, nz = wh[w, W_TZ], wh[w, W_NX], wh[w, W_NY], wh[w, W_NZ]
        vs_h = wh[w, W_VS] * prm[P_H]       # the rim's slip over the soil in this step, m
        r, b, H0, gx, gy = wh[w, W_R], wh[w, W_B], wh[w, W_H0], wh[w, W_GX], wh[w, W_GY]
        k, n = wh[w, W_K], wh[w, W_N]
        push = wh[w, W_PUSH]              # +1 / -1: skidding towards ±t, 0: not pushing
        x_l = xl[w]
        i_lo, i_hi, j_lo, j_hi = _box(wh, w, cell, ring, x_l)
        ti0, tj0 = i_lo >> 4, j_lo >> 4
        L = loc[w]
        pool = 0.0
        n_dep = 0
        for i in range(i_lo, i_hi + 1):
            for j in range(j_lo, j_hi + 1):
                x, y = i * cell, j * cell
                if x < x0 or x > x1 or y < y0 or y > y1:
                    continue
                dx, dy = x - Cx, y - Cy
                al, ac = dx * tx + dy * ty, dx * lx + dy * ly
                if _deposit_cell(al, ac, x_l, b, ring, push):
                    dep[n_dep, 0] = L[(i >> 4) - ti0, (j >> 4) - tj0]
                    dep[n_dep, 1], dep[n_dep, 2] = i & 15, j & 15
                    n_dep += 1
                    continue
                if abs(al) >= x_l or abs(ac) > b / 2.0:
                    continue
                s = L[(i >> 4) - ti0, (j >> 4) - tj0]
                a, c = i & 15, j & 15
                base = H0 + gx * dx + gy * dy
                dh = P[s, F_DH, a, c]
                # the cell's surface point in the wheel's plane (t, n): along a, height e above C;
                # the rim is r − √(r² − a²) above C there; the vertical drop to the rim
                dz = base + dh - Cz
                a_t = al + dz * tz
                e = dx * nx + dy * ny + dz * nz
                if abs(a_t) >= r:
                    continue
                drop = (e - (r - math.sqrt(r * r - a_t * a_t))) / nz
                if drop > -J_CONTACT:                        # under the rim: the soil is sheared
                    P[s, F_J, a, c] += vs_h
                    P[s, F_TOUCH, a, c] = 1.0
                if drop <= 0.0:                              # the rim is above the surface here
                    continue
                D = drop - dh                                # rim depth below the base, m
                P[s, F_STAMP, a, c] = stamp
                P[s, F_TOUCH, a, c] = 1.0
                zu = P[s, F_ZU, a, c]
                if D > zu:
                    zu = D
                    P[s, F_ZU, a, c] = zu
                    p = k * zu ** n
                    if p > P[s, F_PM, a, c]:
                        P[s, F_PM, a, c] = p
                new = max(-D, _rebound(zu, k, n, k0, A_u) - zu)
                if new < dh:
                    dV = (dh - new) * A
                    P[s, F_DH, a, c] = new
                    P[s, F_VC, a, c] += (1.0 - kappa) * dV
                    pool += kappa * dV
                    plastic += dV
                    compact += (1.0 - kappa) * dV
                    pressed += 1.0
        if pool > 0.0 and n_dep == 0:      # no rim cell inside the extent: it compacts instead
            compact += pool
            _compact_rest(P, L, ti0, tj0, i_lo, i_hi, j_lo, j_hi, stamp, pool)
        elif pool > 0.0:                   # bulldozing: equal shares to the rims (and ahead)
            dz = pool / n_dep / A
            for m in range(n_dep):
                s, a, c = dep[m, 0], dep[m, 1], dep[m, 2]
                P[s, F_DH, a, c] += dz
                P[s, F_TOUCH, a, c] = 1.0
                if P[s, F_DH, a, c] > stats[S_HMAX]:
                    stats[S_HMAX] = P[s, F_DH, a, c]
            moved += pool
        if int(stamp) % int(prm[P_EVERY]) == 0:
            _avalanche(P, L, ti0, tj0, i_lo, i_hi, j_lo, j_hi, gx, gy, Cx, Cy, prm, stamp,
                       tx, ty, wh[w, W_DIR], x_l)
    stats[S_PLASTIC] += plastic
    stats[S_MOVED] += moved
    stats[S_COMPACT] += compact
    stats[S_PRESSED] += pressed
    return count


@njit(inline=True)
def _deposit_cell(al, ac, x_l, b, ring, push):
    """Whether a cell at (along, across) of a wheel's patch receives bulldozed soil: the two rims
    beside the patch (|along| < x_l, b/2 < |across| ≤ b/2 + ring) and, for a wheel skidding
    towards ``push``·t, the band ahead (x_l ≤ push·along ≤ x_l + ring, |across| ≤ b/2)."""
    if abs(al) < x_l and b / 2.0 < abs(ac) <= b / 2.0 + ring:
        return True
    return push != 0.0 and x_l <= push * al <= x_l + ring and abs(ac) <= b / 2.0


@njit
def _compact_rest(P, L, ti0, tj0, i_lo, i_hi, j_lo, j_hi, stamp, pool):
    """Book a volume that found no rim cell as compaction of the first pressed cell."""
    for i in range(i_lo, i_hi + 1):
        for j in range(j_lo, j_hi + 1):
            s = L[(i >> 4) - ti0, (j >> 4) - tj0]
            if P[s, F_STAMP, i & 15, j & 15] == stamp:
                P[s, F_VC, i & 15, j & 15] += pool
                return


@njit(inline=True)
def _relaxable(P, L, ti0, tj0, i, j, cell, prm, Cx, Cy, tx, ty, d, x_l, stamp):
    """The pool slot of cell (i, j) if the avalanche may move soil to or from it (inside the
    extent, off the wheel's approach, not under a wheel this step), else -1."""
    x, y = i * cell, j * cell
    if x < prm[P_X0] or x > prm[P_X1] or y < prm[P_Y0] or y > prm[P_Y1]:
        return -1
    if _approach(x - Cx, y - Cy, tx, ty, d, x_l):
        return -1
    s = L[(i >> 4) - ti0, (j >> 4) - tj0]
    if P[s, F_STAMP, i & 15, j & 15] == stamp:
        return -1
    return s


@njit(inline=True)
def _approach(dx, dy, tx, ty, d, x_l):
    """Whether (dx, dy) from C lies on the wheel's approach: beyond x_l along d·t (either way
    for d = 0)."""
    al = dx * tx + dy * ty
    return (abs(al) if d == 0.0 else d * al) > x_l


@njit
def _avalanche(P, L, ti0, tj0, i_lo, i_hi, j_lo, j_hi, gx, gy, Cx, Cy, prm, stamp, tx, ty, d, x_l):
    """The angle-of-repose relaxation on the wheel's box (module docstring); cells under a wheel
    this step (stamp) neither give nor take, nor do the cells ahead of the patch in the direction
    of travel d·t (d = ±1; both sides for a wheel at rest, d = 0): along beyond x_l (they are the
    wheel's own approach, which a relaxation swept from its rims would fill: the next steps would
    press soil that never flowed there, and the wheel reads its surface there)."""
    cell = prm[P_CELL]
    lim = cell * prm[P_TANA]
    h_c = prm[P_HC]
    for _ in range(int(prm[P_ITER])):
        moved = False
        for i in range(i_lo, i_hi + 1):
            for j in range(j_lo, j_hi + 1):
                s = _relaxable(P, L, ti0, tj0, i, j, cell, prm, Cx, Cy, tx, ty, d, x_l, stamp)
                if s < 0:
                    continue
                a, c = i & 15, j & 15
                hA = P[s, F_DH, a, c] + gx * (i * cell - Cx) + gy * (j * cell - Cy)
                for q in range(2):
                    i2, j2 = (i + 1, j) if q == 0 else (i, j + 1)
                    if i2 > i_hi or j2 > j_hi:
                        continue
                    s2 = _relaxable(P, L, ti0, tj0, i2, j2, cell, prm, Cx, Cy, tx, ty, d, x_l, stamp)
                    if s2 < 0:
                        continue
                    a2, c2 = i2 & 15, j2 & 15
                    step = hA - (P[s2, F_DH, a2, c2] + gx * (i2 * cell - Cx) + gy * (j2 * cell - Cy))
                    if abs(step) > lim:
                        m = 0.25 * (abs(step) - lim)
                        if abs(step) <= h_c:     # an intact wall stands: only loose soil slides
                            loose = P[s, F_DH, a, c] if step > 0 else P[s2, F_DH, a2, c2]
                            m = min(m, max(loose, 0.0))
                        if m == 0.0:
                            continue
                        if step < 0:
                            m = -m
                        P[s, F_DH, a, c] -= m
                        P[s2, F_DH, a2, c2] += m
                        P[s, F_TOUCH, a, c] = 1.0
                        P[s2, F_TOUCH, a2, c2] = 1.0
                        hA -= m
                        moved = True
        if not moved:
            break


@njit
def _fill_wh(W_p_C, W_R_C, W_p_O, inc, slip, v_x, u_c, H_b, n_b, r, b, k, n, wh):
    """The write kernel's wheel rows (W_*) from the step's contact (rover_sim.contact) and the
    base surface under each wheel: the base height at C from the plane tangent under O."""
    for w in range(wh.shape[0]):
        nx, ny, nz = n_b[w, 0], n_b[w, 1], n_b[w, 2]
        wh[w, W_CX], wh[w, W_CY], wh[w, W_CZ] = W_p_C[w, 0], W_p_C[w, 1], W_p_C[w, 2]
        wh[w, W_TX], wh[w, W_TY] = W_R_C[w, 0, 0], W_R_C[w, 1, 0]
        wh[w, W_LX], wh[w, W_LY] = W_R_C[w, 0, 1], W_R_C[w, 1, 1]
        wh[w, W_TZ] = W_R_C[w, 2, 0]
        wh[w, W_NX], wh[w, W_NY], wh[w, W_NZ] = W_R_C[w, 0, 2], W_R_C[w, 1, 2], W_R_C[w, 2, 2]
        wh[w, W_R], wh[w, W_B] = r[w], b[w]
        gx, gy = -nx / nz, -ny / nz
        wh[w, W_H0] = H_b[w] + gx * (W_p_C[w, 0] - W_p_O[w, 0]) + gy * (W_p_C[w, 1] - W_p_O[w, 1])
        wh[w, W_GX], wh[w, W_GY] = gx, gy
        wh[w, W_K], wh[w, W_N] = k[w], n
        wh[w, W_ON] = 1.0 if inc[w] else 0.0
        wh[w, W_VS] = math.sqrt(u_c[w, 0] * u_c[w, 0] + u_c[w, 1] * u_c[w, 1])   # rim slip, m/s
        d = 1.0 if v_x[w] > 0.0 else (-1.0 if v_x[w] < 0.0 else 0.0)
        wh[w, W_DIR] = d                     # the direction of travel along t
        # a wheel pushes soil ahead when it skids while moving (the slip of a wheel at rest is
        # the regularisation's, −1 … 1: its settling volume goes to the rims)
        wh[w, W_PUSH] = d if (slip[w] < 0.0 and abs(v_x[w]) > PUSH_MIN_SPEED) else 0.0


@njit
def press_wheels(hk, hv, P, count, prm, stamp, stats, wh, loc, xl, dep, W_p_C, W_R_C, W_p_O, inc,
                 slip, v_x, u_c, z, H_b, n_b, r, b, k, n, z_prev):
    """Step 3 in one call: the wheel rows (:func:`_fill_wh`), :func:`_press`, and each wheel's
    sinkage kept for the next read.  Returns what :func:`_press` returns (z_prev is written only
    when it succeeded)."""
    _fill_wh(W_p_C, W_R_C, W_p_O, inc, slip, v_x, u_c, H_b, n_b, r, b, k, n, wh)
    c = _press(hk, hv, P, count, prm, stamp, stats, wh, loc, xl, dep)
    if c >= 0:
        for i in range(z.shape[0]):
            z_prev[i] = z[i]
    return c


@njit
def wheel_frames(q, ti, tf, O, ax):
    """Wheel centres O (nw, 3) and spin axes (nw, 3) in world at q, from the compiled chain of
    rover_sim._fk (the tables of rover_sim.contact: rows WF_PO, WF_AX)."""
    nc, nw = ti[0, 0], ti[0, 1]
    M = np.empty((nc, 3, 4))
    fk_placements(q, ti[1:1 + nc, :N_INT], tf[:nc, :N_FLOAT], M)
    for i in range(nw):
        s = ti[1 + nc + i, 0]
        for d in range(3):
            o = M[s, d, 3]
            e = 0.0
            for c in range(3):
                o += M[s, d, c] * tf[nc + i, c]
                e += M[s, d, c] * tf[nc + i, 3 + c]
            O[i, d], ax[i, d] = o, e


@njit
def _set_cells(hk, hv, P, count, ij, vals):
    """Load cells (K, 2) with their fields vals (K, 4 or 5: dh, z_u, p_max, V_c, j); returns the
    count or -1 - count when the pool is full."""
    for m in range(ij.shape[0]):
        i, j = ij[m, 0], ij[m, 1]
        s, count = _slot(hk, hv, P, count, i, j, True)
        if s < 0:
            return -1 - count
        a, c = i & 15, j & 15
        for f in range(vals.shape[1]):      # dh, z_u, p_max, V_c (, j)
            P[s, f, a, c] = vals[m, f]
        P[s, F_TOUCH, a, c] = 1.0
    return count


@dataclass(frozen=True)
class DeformableTerrain(Terrain):
    """A base terrain with a deformable layer of cells (module docstring).  Constant: the cells
    live in a :class:`TerrainData` (:meth:`create_data`).  ``height``/``normal`` are the base's
    (what body contact, placement and the playback sample see); the wheels see the cells."""

    base: Terrain
    cell: float = 0.02                 # m, cell side Δ
    extent: tuple[float, float, float, float] = (-1e3, 1e3, -1e3, 1e3)   # m, x0, x1, y0, y1
    flow_fraction: float = 1.0         # -, κ: share of the plastic volume bulldozed to the rims
    repose_angle: float = math.radians(30.0)   # rad, α
    unload_k0: float = 2e8             # N/m³, k_0 of k_u = k_0 + A_u z_u (contact_laws.soil)
    unload_A_u: float = 0.0            # N/m⁴, A_u
    avalanche_iterations: int = 1    # sweeps of each wheel's box per avalanche step
    avalanche_every: int = 4         # steps between avalanche steps (a wheel stays ~10³ steps on
    #                                  a cell: the rims relax as they form, at a quarter the cost)
    snapshots: int = 20                # terrain snapshots in the trace, evenly over the run
    initial: tuple = ()                # (ij (K, 2) int64, vals (K, 4)) cells to start from
    source: str = ""                   # where ``initial`` came from (a trace path)
    kind = "deformable"

    def __post_init__(self):
        check_grid(self.cell, self.extent)

    # the base surface (Terrain's interface)
    def height(self, x, y):
        return self.base.height(x, y)

    def gradient(self, x, y):
        return self.base.gradient(x, y)

    def normal(self, x, y):
        return self.base.normal(x, y)

    def params(self, k0=None, A_u=None, h_c: float = 0.0, h: float = 0.0) -> np.ndarray:
        p = np.zeros(N_P)
        p[P_CELL] = self.cell
        p[P_X0:P_Y1 + 1] = self.extent
        p[P_KAPPA] = self.flow_fraction
        p[P_TANA] = math.tan(self.repose_angle)
        p[P_K0] = self.unload_k0 if k0 is None else k0
        p[P_AU] = self.unload_A_u if A_u is None else A_u
        p[P_ITER] = self.avalanche_iterations
        p[P_HC] = h_c
        p[P_EVERY] = self.avalanche_every
        p[P_H] = h
        return p

    def create_data(self, nw: int, k0: float | None = None, A_u: float | None = None,
                    h_c: float = 0.0, h: float = 0.0) -> "TerrainData":
        """The cells of a run; ``k0, A_u``: the law's soil's unloading line (else the terrain's);
        ``h_c``: the height of a vertical cut the soil's cohesion holds (:func:`critical_height`);
        ``h``: the step size [s] (the shear displacement a cell accumulates)."""
        return TerrainData(self, nw, k0=k0, A_u=A_u, h_c=h_c, h=h)


def critical_height(cohesion: float, friction_angle: float, density: float, gravity: float) -> float:
    """Height of an unsupported vertical cut that a soil's cohesion holds, Rankine/Terzaghi:
    H_c = (4 c / γ) tan(45° + φ/2), γ = ρ g (Terzaghi 1943, Theoretical Soil Mechanics §63)."""
    if cohesion <= 0.0:
        return 0.0
    return 4.0 * cohesion / (density * gravity) * math.tan(math.pi / 4 + friction_angle / 2)


class TerrainData:
    """The cells of one run (module docstring): the tile map, the pool, the per-wheel last
    sinkage, the snapshots and the volume statistics."""

    def __init__(self, terrain: DeformableTerrain, nw: int, capacity: int = 64, k0=None, A_u=None,
                 h_c: float = 0.0, h: float = 0.0):
        self.terrain = terrain
        self.prm = terrain.params(k0, A_u, h_c, h)
        self.P = np.zeros((capacity, N_FIELDS, TILE, TILE))
        self.hk = np.full(4 * capacity, -1, np.int64)     # the tile map: keys, -1 empty
        self.hv = np.zeros(4 * capacity, np.int64)        #               pool slots
        self.count = 0
        self.z_prev = np.zeros(nw)
        self.stats = np.zeros(N_S)
        # the write kernel's workspace (made once, not per step)
        self._loc = np.empty((max(nw, 1), 8, 8), np.int64)   # ≥ the wheel rows a press gets
        self._xl = np.empty(max(nw, 1))
        self._dep = np.empty((128 * 128, 3), np.int64)
        self.stamp = 0.0
        self.snapshots: list[tuple[float, np.ndarray, np.ndarray]] = []
        if terrain.initial:
            ij, vals = terrain.initial
            self.load(np.asarray(ij, np.int64), np.asarray(vals, float))

    def _grow(self, need: int) -> None:
        cap = self.P.shape[0]
        while cap < need:
            cap *= 2
        P = np.zeros((cap, N_FIELDS, TILE, TILE))
        P[:self.count] = self.P[:self.count]
        self.P = P
        hk, hv = np.full(4 * cap, -1, np.int64), np.zeros(4 * cap, np.int64)
        _rehash(self.hk, self.hv, hk, hv)
        self.hk, self.hv = hk, hv

    def load(self, ij: np.ndarray, vals: np.ndarray) -> None:
        while True:
            c = _set_cells(self.hk, self.hv, self.P, self.count, np.ascontiguousarray(ij),
                           np.ascontiguousarray(vals))
            if c >= 0:
                self.count = c
                return
            self.count = -1 - c
            self._grow(2 * self.P.shape[0])

    def press(self, cs, H_b, n_b, r, b, k, n, wh: np.ndarray) -> None:
        """Write every wheel's patch back (step 3) from the step's contact ``cs`` (a
        rover_sim.contact.ContactData) and the base surface under each wheel (``wh``: the
        wheel-row buffer, W_*), growing the pool when it is full."""
        self._retry(press_wheels, wh, cs.W_p_C, cs.W_R_C, cs.W_p_O, cs.in_contact, cs.slip,
                    cs.v_x, cs.u_c, cs.z, H_b, n_b, r, b, k, n, self.z_prev)

    def press_rows(self, wh: np.ndarray) -> None:
        """:meth:`press` from wheel rows already filled (layout W_*: tests, benchmarks)."""
        self._retry(_press, wh)

    def _retry(self, kernel, wh, *args) -> None:
        """``kernel(hk, hv, P, count, prm, stamp, stats, wh, loc, xl, dep, *args)`` (a write
        kernel), growing the pool and calling it again while it reports the pool full."""
        self.stamp += 1.0
        while True:
            c = kernel(self.hk, self.hv, self.P, self.count, self.prm, self.stamp, self.stats, wh,
                       self._loc, self._xl, self._dep, *args)
            if c >= 0:
                self.count = c
                return
            if c == -(1 << 40):
                raise ValueError(f"terrain.cell: {self.terrain.cell:g} m cells are too small for "
                                 "these wheels (a patch spans more than 8 tiles of 16 cells)")
            self.count = -1 - c
            self._grow(2 * self.P.shape[0])

    def cells(self) -> tuple[np.ndarray, np.ndarray]:
        """The touched cells sorted by (i, j): ij (K, 2) int64 and their (dh, z_u, p_max, V_c, j)
        (K, 5)."""
        if self.count == 0:
            return np.zeros((0, 2), np.int64), np.zeros((0, N_VALS))
        used = self.hk != -1
        keys, slots = self.hk[used], self.hv[used]
        ti = (keys >> 32) - _OFF
        tj = (keys & ((1 << 32) - 1)) - _OFF
        touch = self.P[slots, F_TOUCH] != 0.0                       # (T, 16, 16)
        t, a, c = np.nonzero(touch)
        ij = np.stack([ti[t] * TILE + a, tj[t] * TILE + c], axis=1).astype(np.int64)
        vals = self.P[slots[t], :N_VALS, a, c]
        order = np.lexsort((ij[:, 1], ij[:, 0]))
        return ij[order], np.ascontiguousarray(vals[order])

    def volume_balance(self) -> tuple[float, float]:
        """(Σ Δ² dh + Σ V_c, Σ Δ² |dh| + Σ V_c) over the touched cells: the first is zero for a
        mass-conserving run from a flat start (to round-off), the second its scale."""
        _, vals = self.cells()
        A = self.terrain.cell ** 2
        return (float(A * vals[:, 0].sum() + vals[:, 3].sum()),
                float(A * np.abs(vals[:, 0]).sum() + vals[:, 3].sum()))

    def snapshot(self, t: float) -> None:
        ij, vals = self.cells()
        self.snapshots.append((float(t), ij, vals[:, 0].copy()))

    @property
    def nbytes(self) -> int:
        """Memory the cells hold: the pool's allocated tiles and the tile map."""
        return int(self.P.nbytes + self.hk.nbytes + self.hv.nbytes)


def trace_channels(td: TerrainData) -> dict[str, np.ndarray]:
    """The trace's ``terrain_*`` channels (rover_sim.trace) of a run's cells and snapshots."""
    ij, vals = td.cells()
    ch = {"terrain_cell_m": np.array(td.terrain.cell), "terrain_ij": ij,
          "terrain_dh": vals[:, 0].copy(), "terrain_zu": vals[:, 1].copy(),
          "terrain_pmax": vals[:, 2].copy(), "terrain_vc": vals[:, 3].copy(),
          "terrain_j": vals[:, 4].copy()}
    snaps = td.snapshots
    ch["terrain_snap_time"] = np.array([s[0] for s in snaps], float)
    ch["terrain_snap_count"] = np.array([len(s[1]) for s in snaps], np.int64)
    ch["terrain_snap_ij"] = (np.concatenate([s[1] for s in snaps]) if snaps
                             else np.zeros((0, 2), np.int64))
    ch["terrain_snap_dh"] = np.concatenate([s[2] for s in snaps]) if snaps else np.zeros(0)
    return ch


def initial_from_trace(path: str, cell: float) -> tuple[np.ndarray, np.ndarray]:
    """The cells a run left (its trace's ``terrain_*`` channels), to continue on them: (ij, vals)
    with vals (K, 5) = dh, z_u, p_max, V_c, j, exactly as stored."""
    from .trace import TraceError, read_trace

    try:
        tr = read_trace(path)
    except TraceError as exc:
        raise TerrainSpecError(str(exc)) from None
    need = ("terrain_cell_m", "terrain_ij", "terrain_dh", "terrain_zu", "terrain_pmax")
    missing = [k for k in need if k not in tr]
    if missing:
        raise TerrainSpecError(f"{path}: no deformable terrain in this trace (no {missing[0]})")
    c = float(np.asarray(tr["terrain_cell_m"]))
    if c != cell:
        raise TerrainSpecError(f"{path}: terrain_cell_m: the trace's cells are {c:g} m, the "
                               f"scenario's terrain.cell {cell:g} m")
    ij = np.asarray(tr["terrain_ij"], np.int64).reshape(-1, 2)
    K = ij.shape[0]
    cols = [np.asarray(tr[k], float).reshape(-1) for k in need[2:]]
    for extra in ("terrain_vc", "terrain_j"):
        cols.append(np.asarray(tr[extra], float).reshape(-1) if extra in tr else np.zeros(K))
    for k, col in zip(list(need[2:]) + ["terrain_vc", "terrain_j"], cols):
        if col.shape != (K,):
            raise TerrainSpecError(f"{path}: {k}: {col.size} values for {K} cells")
        if not np.all(np.isfinite(col)):
            raise TerrainSpecError(f"{path}: {k}: holds NaN or infinite values")
    return ij, np.stack(cols, axis=1)
