"""Numba kernels of the renderer: height-field march, leaf-voxel DDA, boxes, texture filtering.

Everything here works on plain arrays prepared by ``uavterrain.sim.render.renderer``; nothing knows
which camera asked. Units: metres and radians in the world (ENU); "grid" coordinates ``(u, v)`` are
raster columns and rows (``u = (x - x0) / res``): the sample ``[i, j]`` sits at ``(u, v) = (j, i)``.

Pyramids are stored flat: level ``L`` of a pyramid occupies ``flat[off[L] : off[L] + nh[L]·nw[L]]``
row-major (``(N, 3)`` rows for colour). Level 0 of the max pyramid has one entry per raster *cell*
(the square between four height samples); level ``L`` covers ``2^L x 2^L`` cells.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

SKY, GROUND, LEAF, BODY = 0, 1, 2, 3
BIG = 1e30
#: leaf projection function: mean projected area / leaf area of a spherical leaf-angle distribution
G_LEAF = 0.5

# indices into the float64 parameter vector ``prm`` built by the renderer
P_X0, P_Y0, P_RES, P_VOX, P_ZMIN, P_ZMAX = 0, 1, 2, 3, 4, 5
P_SUN, P_ESUN, P_ESKY, P_SKYRGB, P_BLUR, P_ANISO, P_LSEED = 6, 9, 10, 11, 14, 15, 16
N_PRM = 17
# layout of one row of the ``boxes`` array
B_R, B_C, B_LO, B_HI, B_ALB, B_TEXHALF = 0, 9, 12, 15, 18, 21
N_BOX = 22

_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_GOLD = np.uint64(0x9E3779B97F4A7C15)
_K1 = np.uint64(0xD6E8FEB86659FD93)
_K2 = np.uint64(0xA0761D6478BD642F)
_K3 = np.uint64(0xE7037ED1A0B428DB)
_TO_UNIT = 1.0 / 9007199254740992.0


@njit(cache=True)
def _mix(h):
    # splitmix64 finaliser: every input bit flips about half the output bits
    h ^= h >> np.uint64(30)
    h *= _M1
    h ^= h >> np.uint64(27)
    h *= _M2
    h ^= h >> np.uint64(31)
    return h


@njit(cache=True)
def hash_unit(a, b, c, seed):
    """Uniform float in [0, 1) from four integers; the same inputs always give the same value."""
    # the key wraps modulo 2^64 (negative indices included); the finaliser does the mixing
    h = (np.uint64(np.int64(a)) * _K1 + np.uint64(np.int64(b)) * _K2
         + np.uint64(np.int64(c)) * _K3 + np.uint64(np.int64(seed)) * _GOLD)
    return float(_mix(h) >> np.uint64(11)) * _TO_UNIT


@njit(cache=True)
def leaf_plane(ix, iy, iz, seed, e):
    """The leaf of voxel (ix, iy, iz): plane ``n · (x - c) = s`` clipped to the voxel (centre c).

    The normal is uniform on the sphere and the offset uniform over the voxel's extent along it
    (``|s| <= e·|n|₁/2``): such a random plane crosses any chord of length l inside the voxel
    with probability ``l / 3e`` whatever its direction (Cauchy-Crofton), which makes the canopy
    exactly isotropic. Returns (nx, ny, nz, s).
    """
    nz = 2.0 * hash_unit(ix, iy, iz, seed + 1) - 1.0
    phi = 2.0 * math.pi * hash_unit(ix, iy, iz, seed + 2)
    rho = math.sqrt(max(0.0, 1.0 - nz * nz))
    nx, ny = rho * math.cos(phi), rho * math.sin(phi)
    width = e * (abs(nx) + abs(ny) + abs(nz))
    return nx, ny, nz, (hash_unit(ix, iy, iz, seed + 3) - 0.5) * width


# -- bodies ------------------------------------------------------------------------------------

@njit(cache=True)
def hit_boxes(o, d, boxes):
    """Nearest entry of the ray into an oriented box it starts outside of: (t, box, axis, side)."""
    best_t, best_b, best_axis, best_side = BIG, -1, 0, 0
    for b in range(boxes.shape[0]):
        inside = True
        t0, t1, axis, side = -BIG, BIG, 0, 0
        for k in range(3):
            # box-frame coordinate k of the origin and direction (R is world_from_box, row-major)
            r0, r1, r2 = boxes[b, B_R + k], boxes[b, B_R + 3 + k], boxes[b, B_R + 6 + k]
            ol = (r0 * (o[0] - boxes[b, B_C]) + r1 * (o[1] - boxes[b, B_C + 1])
                  + r2 * (o[2] - boxes[b, B_C + 2]))
            dl = r0 * d[0] + r1 * d[1] + r2 * d[2]
            lo, hi = boxes[b, B_LO + k], boxes[b, B_HI + k]
            if ol < lo or ol > hi:
                inside = False
            if abs(dl) < 1e-15:
                if ol < lo or ol > hi:
                    t0, t1 = BIG, -BIG
                continue
            ta, tb = (lo - ol) / dl, (hi - ol) / dl
            s = 0
            if ta > tb:
                ta, tb, s = tb, ta, 1
            if ta > t0:
                t0, axis, side = ta, k, s
            t1 = min(t1, tb)
        # a ray starting inside a box (a camera inside its own body) does not see that box
        if inside or t0 > t1 or t0 <= 0.0:
            continue
        if t0 < best_t:
            best_t, best_b, best_axis, best_side = t0, b, axis, side
    return best_t, best_b, best_axis, best_side


@njit(cache=True)
def under_a_box(x, y, boxes):
    """Whether ENU ``(x, y)`` lies in the footprint of a box: its body has pushed the plants
    aside."""
    for b in range(boxes.shape[0]):
        inside = True
        for k in range(2):
            r0, r1 = boxes[b, B_R + k], boxes[b, B_R + 3 + k]
            ol = r0 * (x - boxes[b, B_C]) + r1 * (y - boxes[b, B_C + 1])
            if ol < boxes[b, B_LO + k] or ol > boxes[b, B_HI + k]:
                inside = False
        if inside:
            return True
    return False


@njit(cache=True)
def shade_box(o, d, t, b, axis, side, boxes, box_tex, prm):
    """Lambertian radiance (r, g, b) of a box face; the +z face carries the roof texture."""
    sgn = 1.0 if side == 1 else -1.0
    nx, ny, nz = (sgn * boxes[b, B_R + axis], sgn * boxes[b, B_R + 3 + axis],
                  sgn * boxes[b, B_R + 6 + axis])
    r, g, bl = boxes[b, B_ALB], boxes[b, B_ALB + 1], boxes[b, B_ALB + 2]
    half = boxes[b, B_TEXHALF]
    if axis == 2 and side == 1 and half > 0.0:
        lx, ly = 0.0, 0.0
        for m in range(3):
            p = o[m] + t * d[m] - boxes[b, B_C + m]
            lx += boxes[b, B_R + 3 * m] * p
            ly += boxes[b, B_R + 3 * m + 1] * p
        if abs(lx) < half and abs(ly) < half:
            # texture rows run from the front (+x) backwards, columns from left (+y) to right
            nt = box_tex.shape[1]
            row = min(nt - 1, int((half - lx) / (2.0 * half) * nt))
            col = min(nt - 1, int((half - ly) / (2.0 * half) * nt))
            r = g = bl = box_tex[b, row, col]
    light = _irradiance(nx, ny, nz, prm, 1.0, 1.0)
    return r * light, g * light, bl * light


@njit(cache=True)
def _irradiance(nx, ny, nz, prm, t_sun, t_sky):
    # direct sun on the normal plus a uniform sky seen by the upper part of the hemisphere, over pi
    cos_sun = nx * prm[P_SUN] + ny * prm[P_SUN + 1] + nz * prm[P_SUN + 2]
    direct = prm[P_ESUN] * max(cos_sun, 0.0) * t_sun
    return (direct + prm[P_ESKY] * 0.5 * (1.0 + nz) * t_sky) / math.pi


# -- terrain -----------------------------------------------------------------------------------

@njit(cache=True)
def _first_root(c0, c1, c2, s_max):
    """Smallest s in [0, s_max] with c0 + c1·s + c2·s² <= 0, given c0 > 0; BIG if none."""
    if abs(c2) < 1e-12 * (abs(c1) + 1e-12):
        if c1 < 0.0:
            s = -c0 / c1
            if s <= s_max:
                return s
        return BIG
    disc = c1 * c1 - 4.0 * c2 * c0
    if disc < 0.0:
        return BIG
    sq = math.sqrt(disc)
    q = -0.5 * (c1 + sq) if c1 >= 0.0 else -0.5 * (c1 - sq)
    r1, r2 = q / c2, (c0 / q if q != 0.0 else BIG)
    lo, hi = min(r1, r2), max(r1, r2)
    if lo >= 0.0 and lo <= s_max:
        return lo
    if hi >= 0.0 and hi <= s_max:
        return hi
    return BIG


@njit(cache=True)
def _dda_axis(o, d, e, t):
    # voxel index at t, step, parameter of the next boundary crossing, and spacing of crossings
    i = int(math.floor((o + t * d) / e))
    if d > 1e-15:
        return i, 1, ((i + 1) * e - o) / d, e / d
    if d < -1e-15:
        return i, -1, (i * e - o) / d, -e / d
    return i, 0, BIG, BIG


@njit(cache=True)
def _cell_index(p, q, n):
    # cell of grid coordinate p, nudged along the direction of travel q so that a point exactly
    # on a cell boundary belongs to the cell the ray is entering
    bias = 1e-7 if q > 0.0 else (-1e-7 if q < 0.0 else 0.0)
    return min(max(int(math.floor(p + bias)), 0), n - 1)


@njit(cache=True)
def march_terrain(o, d, t_limit, height, ctop, leafp, mx, gx, cf, mx_off, mx_h, mx_w, prm,
                  boxes):
    """First ground or leaf hit of a unit ray before ``t_limit``.

    Returns (kind, t, through_canopy, ix, iy, iz); kind is SKY when nothing is hit.

    Three pyramids share one layout: ``mx`` bounds the ground and leaf tops, ``gx`` the ground
    alone, ``cf`` flags nodes that may hold leaves. The ray jumps to where it sinks below a
    node's ``mx`` bound and skips the node if it leaves first. Inside a small leafy node that
    it crosses above the ground bound, only the leaf voxels are walked (3-D DDA, whose state
    carries over from node to node); at a single cell the bilinear ground patch is also solved
    exactly (quadratic in t), so no ground feature is ever stepped over.

    Leaves: a voxel of edge e holds a leaf iff its centre lies between the ground and the canopy
    top of the raster sample nearest to it and hash(ix, iy, iz, seed) < leafp, with
    leafp = 3·(1 - exp(-G·LAD·e)); the leaf is the random plane of :func:`leaf_plane`. A ray
    crossing a voxel over a chord l then meets a leaf with probability (1 - exp(-G·LAD·e))·l/e,
    so the gap fraction along any path of length L through the canopy is exp(-G·LAD·L):
    exp(-G·LAI) at nadir, exp(-G·LAI/cos θ) at zenith angle θ (Beer-Lambert with a spherical
    leaf-angle distribution).
    """
    x0, y0, res, e = prm[P_X0], prm[P_Y0], prm[P_RES], prm[P_VOX]
    nh, nw = height.shape
    pu, pv = (o[0] - x0) / res, (o[1] - y0) / res
    du, dv, dz = d[0] / res, d[1] / res, d[2]
    t0, t1 = 0.0, t_limit
    pos = (pu, pv, o[2])
    dirs = (du, dv, dz)
    lows = (0.0, 0.0, prm[P_ZMIN] - 1e-3)
    highs = (nw - 1.0, nh - 1.0, prm[P_ZMAX])
    for k in range(3):
        if abs(dirs[k]) < 1e-15:
            if pos[k] < lows[k] or pos[k] > highs[k]:
                return SKY, BIG, False, 0, 0, 0
            continue
        ta, tb = (lows[k] - pos[k]) / dirs[k], (highs[k] - pos[k]) / dirs[k]
        if ta > tb:
            ta, tb = tb, ta
        t0, t1 = max(t0, ta), min(t1, tb)
    if t0 >= t1:
        return SKY, BIG, False, 0, 0, 0
    seed = np.int64(prm[P_LSEED])
    inv_res = 1.0 / res
    inv_du = 1.0 / du if du != 0.0 else BIG
    inv_dv = 1.0 / dv if dv != 0.0 else BIG
    inv_dz = 1.0 / dz if dz != 0.0 else BIG
    ncu, ncv = nw - 1, nh - 1
    top = mx_off.shape[0] - 1
    # start at the level whose nodes span the ray's whole horizontal path through the height band
    span = max(abs(du), abs(dv)) * (t1 - t0)
    level = top if span > 2.0 ** top else min(top, int(math.log2(span + 1.0)) + 1)
    through = False
    dda_t = -1.0  # t up to which the voxel walk has run; any other t restarts it
    dda_tv = 0.0  # entry parameter of the voxel the walk stopped at (not yet tested)
    col_x = col_y = np.int64(-(1 << 62))  # voxel column whose raster sample is cached
    col_p = col_g = col_top = np.float32(0.0)
    # a leaf met beyond the current node's segment: returned unless the ground comes first
    leaf_t, lx, ly, lz = BIG, 0, 0, 0
    ix = iy = iz = sx = sy = sz = 0
    tvx = tvy = tvz = dvx = dvy = dvz = 0.0
    t = t0
    cj, ci = _cell_index(pu + t * du, du, ncu), _cell_index(pv + t * dv, dv, ncv)
    while t < t1:
        if t >= leaf_t:
            return LEAF, leaf_t, through, lx, ly, lz
        nj, ni = cj >> level, ci >> level
        if du > 0.0:
            tx = (((nj + 1) << level) - pu) * inv_du
        elif du < 0.0:
            tx = ((nj << level) - pu) * inv_du
        else:
            tx = BIG
        if dv > 0.0:
            ty = (((ni + 1) << level) - pv) * inv_dv
        elif dv < 0.0:
            ty = ((ni << level) - pv) * inv_dv
        else:
            ty = BIG
        te = min(tx, ty, t1)
        if te <= t:
            te = min(t + 1e-9, t1)  # rounding guard: always move forward
        node = mx_off[level] + ni * mx_w[level] + nj
        bound = mx[node]
        # parameter where the ray sinks to the node's bound (the ray is above it before)
        if dz < 0.0:
            tin = max(t, (bound - o[2]) * inv_dz)
        else:
            tin = t if o[2] + t * dz <= bound else BIG
        if tin < te:
            z_low = o[2] + (te if dz < 0.0 else tin) * dz
            tg = BIG
            if level > 0:
                if not (level <= 4 and cf[node] and z_low > gx[node]):
                    if tin > t:
                        t = tin
                        cj = _cell_index(pu + t * du, du, ncu)
                        ci = _cell_index(pv + t * dv, dv, ncv)
                    level -= 1
                    continue
                walk_end = te  # leaves only: the ground stays below the ray in this node
            else:
                if z_low <= gx[node]:
                    h00, h01 = height[ci, cj], height[ci, cj + 1]
                    h10, h11 = height[ci + 1, cj], height[ci + 1, cj + 1]
                    a0, b0 = pu + tin * du - cj, pv + tin * dv - ci
                    ha, hb, hk = h01 - h00, h10 - h00, h00 - h01 - h10 + h11
                    c0 = o[2] + tin * dz - (h00 + ha * a0 + hb * b0 + hk * a0 * b0)
                    if c0 <= 0.0:
                        tg = tin
                    else:
                        c1 = dz - (ha * du + hb * dv + hk * (a0 * dv + b0 * du))
                        sg = _first_root(c0, c1, -hk * du * dv, te - tin)
                        if sg < BIG:
                            tg = tin + sg
                walk_end = min(te, tg) if cf[node] else -1.0
            if walk_end >= tin and leaf_t == BIG:
                through = True
                if dda_t != tin:
                    tm = tin + 1e-9
                    ix, sx, tvx, dvx = _dda_axis(o[0], d[0], e, tm)
                    iy, sy, tvy, dvy = _dda_axis(o[1], d[1], e, tm)
                    iz, sz, tvz, dvz = _dda_axis(o[2], d[2], e, tm)
                    tv = tin
                else:
                    tv = dda_tv
                while tv < walk_end:
                    if ix != col_x or iy != col_y:
                        # the raster sample under this voxel column (nearest to its centre)
                        col_x, col_y = ix, iy
                        i = int(math.floor(((iy + 0.5) * e - y0) * inv_res + 0.5))
                        j = int(math.floor(((ix + 0.5) * e - x0) * inv_res + 0.5))
                        i, j = min(max(i, 0), nh - 1), min(max(j, 0), nw - 1)
                        col_p, col_g, col_top = leafp[i, j], height[i, j], ctop[i, j]
                    zc = (iz + 0.5) * e
                    if col_p > 0.0 and zc <= col_top and zc >= col_g:
                        if (hash_unit(ix, iy, iz, seed) < col_p
                                and not under_a_box((ix + 0.5) * e, (iy + 0.5) * e, boxes)):
                            nx, ny, nz, off = leaf_plane(ix, iy, iz, seed, e)
                            nd = nx * d[0] + ny * d[1] + nz * d[2]
                            if nd != 0.0:
                                t_leaf = (off - nx * (o[0] - (ix + 0.5) * e)
                                          - ny * (o[1] - (iy + 0.5) * e) - nz * (o[2] - zc)) / nd
                                if t_leaf >= max(tv, tin) and t_leaf < min(tvx, min(tvy, tvz)):
                                    # voxels further on start after this one ends: the first
                                    # leaf found is the nearest
                                    if t_leaf <= walk_end:
                                        return LEAF, t_leaf, through, ix, iy, iz
                                    leaf_t, lx, ly, lz = t_leaf, ix, iy, iz
                                    break
                    if tvx <= tvy and tvx <= tvz:
                        tv, ix, tvx = tvx, ix + sx, tvx + dvx
                    elif tvy <= tvz:
                        tv, iy, tvy = tvy, iy + sy, tvy + dvy
                    else:
                        tv, iz, tvz = tvz, iz + sz, tvz + dvz
                dda_t, dda_tv = walk_end, tv
            if tg < BIG:
                if leaf_t < tg:
                    return LEAF, leaf_t, through, lx, ly, lz
                return GROUND, tg, through, 0, 0, 0
        # done with this node: climb when the next node has another parent
        t = te
        cj, ci = _cell_index(pu + t * du, du, ncu), _cell_index(pv + t * dv, dv, ncv)
        if level < top and ((cj >> (level + 1)) != (nj >> 1) or (ci >> (level + 1)) != (ni >> 1)):
            level += 1
    if leaf_t <= t1:
        return LEAF, leaf_t, through, lx, ly, lz
    return SKY, BIG, through, 0, 0, 0


# -- texture filtering -------------------------------------------------------------------------

@njit(cache=True)
def _bilinear3(tex, off, nh, nw, x, y):
    x = min(max(x, 0.0), nw - 1.0)
    y = min(max(y, 0.0), nh - 1.0)
    j0, i0 = int(x), int(y)
    j1, i1 = min(j0 + 1, nw - 1), min(i0 + 1, nh - 1)
    fx, fy = x - j0, y - i0
    a, b = off + i0 * nw, off + i1 * nw
    w00, w01, w10, w11 = (1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy
    r = w00 * tex[a + j0, 0] + w01 * tex[a + j1, 0] + w10 * tex[b + j0, 0] + w11 * tex[b + j1, 0]
    g = w00 * tex[a + j0, 1] + w01 * tex[a + j1, 1] + w10 * tex[b + j0, 1] + w11 * tex[b + j1, 1]
    bl = w00 * tex[a + j0, 2] + w01 * tex[a + j1, 2] + w10 * tex[b + j0, 2] + w11 * tex[b + j1, 2]
    return r, g, bl


@njit(cache=True)
def _level_variance(level):
    # variance (cells²) of the kernel behind a texel of pyramid level L: the [1 3 3 1]/8 steps
    # (0.75 · 4^(k-1) each) plus the bilinear tent of that level (4^L / 6)
    return (5.0 / 12.0) * 4.0 ** level - 0.25


@njit(cache=True)
def sample_footprint(tex, off, nh, nw, u, v, aux, auy, avx, avy, prm):
    """Mean radiance over a pixel footprint centred at grid point (u, v).

    The footprint is the parallelogram spanned by (aux, auy) and (avx, avy), in cells. The
    filter has standard deviation ``prm[P_BLUR]`` x the footprint along both of its axes; the
    default 1/sqrt(6) is the tent of two footprints, i.e. the pixel box convolved with a box of
    the same size standing for the optics and demosaicing of a real camera (MTF sinc²). Across,
    the pyramid level supplies it (two levels blended to the exact variance); along the major
    axis, tent-weighted taps one kernel-width apart supply the rest, at most ``prm[P_ANISO]``.
    """
    p = aux * aux + avx * avx
    r = auy * auy + avy * avy
    q = aux * auy + avx * avy
    mean, dev = 0.5 * (p + r), math.sqrt(0.25 * (p - r) ** 2 + q * q)
    beta2 = prm[P_BLUR] * prm[P_BLUR]
    v_major = beta2 * (mean + dev)
    v_kernel = beta2 * max(mean - dev, 0.0)
    max_aniso = prm[P_ANISO]
    spacing = max(1.0, 1.55 * math.sqrt(v_kernel))
    half = math.sqrt(6.0 * max(v_major - v_kernel, 0.0))  # tent half-width giving the rest
    taps = max(1, int(math.ceil(2.0 * half / spacing - 0.5)))
    if taps > max_aniso:
        # too elongated for the tap budget: widen the kernel until the taps overlap again
        taps = int(max_aniso)
        v_kernel = max(v_kernel, (2.0 * half / max_aniso / 1.55) ** 2)
        half = math.sqrt(6.0 * max(v_major - v_kernel, 0.0))
    ax, ay = 1.0, 0.0
    if taps > 1:
        # eigenvector of [[p, q], [q, r]] for the larger eigenvalue: the footprint's long axis
        lam = mean + dev
        ex, ey = (q, lam - p) if abs(lam - p) > abs(lam - r) else (lam - r, q)
        en = math.sqrt(ex * ex + ey * ey)
        if en > 0.0:
            ax, ay = ex / en, ey / en
    nlev = off.shape[0]
    l0, f = 0, 0.0
    if v_kernel > _level_variance(0):
        l0 = min(int(math.floor(0.5 * math.log2((v_kernel + 0.25) * 2.4))), nlev - 1)
        if l0 < nlev - 1:
            v0, v1 = _level_variance(l0), _level_variance(l0 + 1)
            f = min(max((v_kernel - v0) / (v1 - v0), 0.0), 1.0)
    l1 = min(l0 + 1, nlev - 1)
    s0, s1 = 1.0 / float(1 << l0), 1.0 / float(1 << l1)
    blend = f > 1e-3
    rr = gg = bb = wsum = 0.0
    for k in range(taps):
        x_k = ((k + 0.5) / taps - 0.5) * 2.0 * half
        w_k = 1.0 - abs(x_k) / half if taps > 1 else 1.0
        uk, vk = u + x_k * ax + 0.5, v + x_k * ay + 0.5
        r0, g0, b0 = _bilinear3(tex, off[l0], nh[l0], nw[l0], uk * s0 - 0.5, vk * s0 - 0.5)
        if blend:
            r1, g1, b1 = _bilinear3(tex, off[l1], nh[l1], nw[l1], uk * s1 - 0.5, vk * s1 - 0.5)
            r0, g0, b0 = r0 + f * (r1 - r0), g0 + f * (g1 - g0), b0 + f * (b1 - b0)
        rr += w_k * r0
        gg += w_k * g0
        bb += w_k * b0
        wsum += w_k
    return rr / wsum, gg / wsum, bb / wsum


@njit(cache=True)
def shade_leaf(d, ix, iy, iz, height, ctop, lad, canopy_alb, prm):
    """Radiance of the leaf of a voxel: its normal turned to the viewer, light dimmed with depth."""
    e, seed = prm[P_VOX], np.int64(prm[P_LSEED])
    nh, nw = height.shape
    i = min(max(int(math.floor(((iy + 0.5) * e - prm[P_Y0]) / prm[P_RES] + 0.5)), 0), nh - 1)
    j = min(max(int(math.floor(((ix + 0.5) * e - prm[P_X0]) / prm[P_RES] + 0.5)), 0), nw - 1)
    nx, ny, nz, _ = leaf_plane(ix, iy, iz, seed, e)
    h3 = hash_unit(ix, iy, iz, seed + 4)
    if nx * d[0] + ny * d[1] + nz * d[2] > 0.0:
        nx, ny, nz = -nx, -ny, -nz
    # leaves deeper in the canopy are shaded by those above them (Beer-Lambert on the light)
    tau = G_LEAF * lad[i, j] * max(ctop[i, j] - (iz + 0.5) * e, 0.0)
    light = _irradiance(nx, ny, nz, prm, math.exp(-tau / max(prm[P_SUN + 2], 0.05)),
                        math.exp(-1.66 * tau))
    light *= 0.75 + 0.5 * h3
    return canopy_alb[i, j, 0] * light, canopy_alb[i, j, 1] * light, canopy_alb[i, j, 2] * light


# -- one ray, one image ------------------------------------------------------------------------

@njit(cache=True, inline="always")
def trace_ray(o, dun, d, eu, ev, height, ctop, leafp, lad, canopy_alb, mx, gx, cf, mx_off, mx_h,
              mx_w, tex, tex_off, tex_h, tex_w, boxes, box_tex, prm):
    """Trace the ray ``o + s·dun`` of one pixel (or sub-pixel) and shade what it hits.

    ``dun`` is the un-normalised ray ``R_world_cam K⁻¹ (u, v, 1)``, ``eu`` and ``ev`` its change
    per pixel step in u and v: they give the pixel's footprint on the ground; ``d`` (3,) is
    scratch space for the unit direction (no allocation per ray). Returns
    (kind, t, through_canopy, r, g, b) with t the distance (m) along the unit ray.
    """
    norm = math.sqrt(dun[0] * dun[0] + dun[1] * dun[1] + dun[2] * dun[2])
    for k in range(3):
        d[k] = dun[k] / norm
    tb, b, axis, side = hit_boxes(o, d, boxes)
    kind, t, through, ix, iy, iz = march_terrain(o, d, tb, height, ctop, leafp, mx, gx, cf,
                                                 mx_off, mx_h, mx_w, prm, boxes)
    if kind == SKY and tb < BIG:
        kind, t = BODY, tb
    if kind == SKY:
        return SKY, BIG, through, prm[P_SKYRGB], prm[P_SKYRGB + 1], prm[P_SKYRGB + 2]
    if kind == LEAF:
        r, g, bl = shade_leaf(d, ix, iy, iz, height, ctop, lad, canopy_alb, prm)
        return LEAF, t, through, r, g, bl
    if kind == BODY:
        r, g, bl = shade_box(o, d, t, b, axis, side, boxes, box_tex, prm)
        return BODY, t, through, r, g, bl
    # ground: footprint of the pixel on the horizontal plane through the hit, in cells
    res = prm[P_RES]
    s = t / norm
    dz = dun[2] if abs(dun[2]) > 1e-9 else (1e-9 if dun[2] >= 0.0 else -1e-9)
    aux, auy = s * (eu[0] - dun[0] * eu[2] / dz) / res, s * (eu[1] - dun[1] * eu[2] / dz) / res
    avx, avy = s * (ev[0] - dun[0] * ev[2] / dz) / res, s * (ev[1] - dun[1] * ev[2] / dz) / res
    u = (o[0] + t * d[0] - prm[P_X0]) / res
    v = (o[1] + t * d[1] - prm[P_Y0]) / res
    r, g, bl = sample_footprint(tex, tex_off, tex_h, tex_w, u, v, aux, auy, avx, avy, prm)
    return GROUND, t, through, r, g, bl


@njit(cache=True, parallel=True)
def render_image(M, o, stride, seed, max_sub, height, ctop, leafp, lad, canopy_alb, mx, gx, cf,
                 mx_off, mx_h, mx_w, tex, tex_off, tex_h, tex_w, boxes, box_tex, prm,
                 out_rgb, out_t, out_kind, out_xyz):
    """Render every pixel of an image (the shape of ``out_t``) into the ``out_*`` arrays.

    ``M`` (3, 3) = ``R_world_cam K⁻¹`` maps homogeneous pixels to world rays from ``o`` (3,).
    Hits (t, kind, point) are those of the pixel-centre ray. A pixel whose ray crossed leaves
    smaller than its footprint, or met a body, is re-sampled with n x n jittered sub-rays
    (n <= max_sub) so that it integrates its footprint rather than point-sampling it.
    """
    nrows, ncols = out_t.shape
    eu = M[:, 0].copy()
    ev = M[:, 1].copy()
    pix = math.sqrt(eu[0] * eu[0] + eu[1] * eu[1] + eu[2] * eu[2])
    e = prm[P_VOX]
    # rows are dealt to the threads in a scrambled order: sky rows are cheap and ground rows
    # dear, so contiguous blocks would leave one core idle
    for r in prange(nrows):
        row = (r * stride) % nrows
        dun = np.empty(3)
        d = np.empty(3)
        fu = np.empty(3)
        fv = np.empty(3)
        for col in range(ncols):
            # sample -1 is the pixel-centre ray; it decides whether n x n sub-rays follow
            sample, n = -1, 1
            acc_r = acc_g = acc_b = 0.0
            while True:
                if sample < 0:
                    su, sv = float(col), float(row)
                    for k in range(3):
                        fu[k], fv[k] = eu[k], ev[k]
                else:
                    a, b = sample // n, sample % n
                    su = col + (a + hash_unit(col, row, sample, seed)) / n - 0.5
                    sv = row + (b + hash_unit(col, row, sample, seed + 7919)) / n - 0.5
                for k in range(3):
                    dun[k] = M[k, 0] * su + M[k, 1] * sv + M[k, 2]
                kind, t, through, cr, cg, cb = trace_ray(
                    o, dun, d, fu, fv, height, ctop, leafp, lad, canopy_alb, mx, gx, cf, mx_off,
                    mx_h, mx_w, tex, tex_off, tex_h, tex_w, boxes, box_tex, prm)
                if sample >= 0:
                    acc_r += cr
                    acc_g += cg
                    acc_b += cb
                    sample += 1
                    if sample == n * n:
                        cr, cg, cb = acc_r / (n * n), acc_g / (n * n), acc_b / (n * n)
                        break
                    continue
                norm = math.sqrt(dun[0] * dun[0] + dun[1] * dun[1] + dun[2] * dun[2])
                out_kind[row, col] = kind
                if kind == SKY:
                    out_t[row, col] = np.inf
                    for k in range(3):
                        out_xyz[row, col, k] = np.nan
                else:
                    out_t[row, col] = t
                    for k in range(3):
                        out_xyz[row, col, k] = o[k] + t * dun[k] / norm
                if kind == BODY:
                    n = min(max_sub, 2)
                elif through and kind != SKY and t * pix / norm > e:
                    n = min(max_sub, max(2, int(math.ceil(t * pix / norm / e))))
                if n == 1:
                    break
                sample = 0
                for k in range(3):
                    fu[k], fv[k] = eu[k] / n, ev[k] / n
            out_rgb[row, col, 0] = cr
            out_rgb[row, col, 1] = cg
            out_rgb[row, col, 2] = cb


@njit(cache=True, parallel=True)
def horizon_cos2(height, slope_x, slope_y, offsets_i, offsets_j, inv_run, direction_of, out):
    """Mean over azimuths of cos² of each cell's horizon elevation (see ``sky_view_factor``).

    ``offsets_i``/``offsets_j`` (K,) int: the cells marched, ``inv_run`` (K,) float32 one over
    their distance, each tagged with its azimuth in ``direction_of`` (K,) int in [0, D); heights
    and slopes in cell units. The rise of a cell is measured above the plane of
    ``slope_x``/``slope_y`` (per cell, rise over run in cell units) through the cell.
    """
    rows, cols = height.shape
    directions = direction_of.max() + 1
    for i in prange(rows):
        tan_h = np.zeros(directions, np.float32)
        for j in range(cols):
            tan_h[:] = 0.0
            z0 = height[i, j]
            sx = slope_x[i, j]
            sy = slope_y[i, j]
            for k in range(offsets_i.shape[0]):
                ii = i + offsets_i[k]
                jj = j + offsets_j[k]
                if ii < 0 or ii >= rows or jj < 0 or jj >= cols:
                    continue
                di = offsets_i[k]
                dj = offsets_j[k]
                t = (height[ii, jj] - z0 - sx * dj - sy * di) * inv_run[k]
                d = direction_of[k]
                if t > tan_h[d]:
                    tan_h[d] = t
            total = 0.0
            for d in range(directions):
                total += 1.0 / (1.0 + tan_h[d] * tan_h[d])
            out[i, j] = total / directions
