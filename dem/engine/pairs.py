"""Verlet neighbour list on a periodic (possibly sheared) cell, built with cell lists.

Particles are binned in fractional coordinates s = H⁻¹x. Along each cell vector the
number of bins is chosen so that a bin is at least one cut-off thick *perpendicular to the
opposite faces* (thickness V/|a_i × a_j|), so in any cell shape every pair within the
cut-off lies in adjacent bins. The integer periodic image of each pair is found once per
build and stored as an index into the 27 image shifts (``image_index``); the force loop
then needs no rounding at all.

Members of one clump share a rigid group (``grp``) and are never paired.

Contact history (tangential force, rolling moment) is carried across a rebuild by looking
up the pair (i, j) among the old pairs of i, which are stored contiguously (CSR offsets).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .cell import inverse3, face_thickness
from .layout import PR
from .threads import renamed


@njit(cache=True, error_model="numpy")
def image_index(kx, ky, kz):
    return (kx + 1) * 9 + (ky + 1) * 3 + (kz + 1)


@njit(cache=True, error_model="numpy")
def image_shifts(h, table):
    """table[k] = H @ (kx, ky, kz) for the 27 integer images."""
    for kx in range(-1, 2):
        for ky in range(-1, 2):
            for kz in range(-1, 2):
                k = image_index(kx, ky, kz)
                for a in range(3):
                    table[k, a] = h[a, 0] * kx + h[a, 1] * ky + h[a, 2] * kz


@njit(cache=True, error_model="numpy")
def wrap_positions(pdat, h, hinv, dim):
    """Map every centre back into the primary cell (fractional coordinates in [0, 1))."""
    n = pdat.shape[0]
    for i in range(n):
        s0 = hinv[0, 0] * pdat[i, 0] + hinv[0, 1] * pdat[i, 1] + hinv[0, 2] * pdat[i, 2]
        s1 = hinv[1, 0] * pdat[i, 0] + hinv[1, 1] * pdat[i, 1] + hinv[1, 2] * pdat[i, 2]
        s2 = hinv[2, 0] * pdat[i, 0] + hinv[2, 1] * pdat[i, 1] + hinv[2, 2] * pdat[i, 2]
        f0 = math.floor(s0)
        f1 = math.floor(s1)
        f2 = math.floor(s2) if dim == 3 else 0.0
        if f0 != 0.0 or f1 != 0.0 or f2 != 0.0:
            for a in range(3):
                pdat[i, a] -= h[a, 0] * f0 + h[a, 1] * f1 + h[a, 2] * f2


@njit(cache=True, error_model="numpy")
def _add_pair(i, j, k, new_ij, n):
    if n < new_ij.shape[0]:
        new_ij[n, 0] = i
        new_ij[n, 1] = j
        new_ij[n, 2] = k
    return n + 1


@njit(cache=True, error_model="numpy")
def _carry_history(p0, p1, new_ij, new_hist, old_ij, old_hist, old_off):
    """History of new pairs p0..p1−1: that of the same (i, j) among the old pairs of i, else
    zero. History rows are structure-of-arrays (hist[component, pair]), so walking p in
    order writes every row as a stream. (Called per range, not per pair: each call of a
    Numba function increments and decrements its arrays' reference counts, atomically.)"""
    for p in range(p0, p1):
        i = new_ij[p, 0]
        j = new_ij[p, 1]
        q_old = -1
        for q in range(old_off[i], old_off[i + 1]):
            if old_ij[q, 1] == j:
                q_old = q
                break
        if q_old >= 0:
            for c in range(new_hist.shape[0]):
                new_hist[c, p] = old_hist[c, q_old]
        else:
            for c in range(new_hist.shape[0]):
                new_hist[c, p] = 0.0


@njit(cache=True, error_model="numpy")
def _search_bins(b_lo, b_hi, nb, dim, rows, cnt, members, xs, gs, h, skin, raw, r0, r1):
    """Pairs within the cut-off found from bins b_lo..b_hi−1 (half shell), written as
    (i, j, image) with i < j to raw[r0:r1] in order of discovery. Returns how many were
    found; past r1 they are counted, not written.

    A bin's neighbours are taken a *row* at a time: along the last binned axis the bins
    b − 1, b, b + 1 are contiguous in the bin-ordered candidates, so a row is one range (two
    where it wraps round the cell) instead of three short loops, which spares the loop
    set-up per bin (finer bins searched two out would hold fewer candidates but pay more
    set-ups; docs/performance.md has the figures). ``rows`` holds the (plane) offsets of the
    half shell's rows (``half_shell_rows``); rows[0] = (0, 0) is the bin's own row, searched
    from the bin itself forwards."""
    found = 0
    if dim == 3:
        n0, n1, nr = nb[0], nb[1], nb[2]
    else:
        n0, n1, nr = 1, nb[0], nb[1]
    for b in range(b_lo, b_hi):
        br = b % nr
        row = b // nr
        p1 = row % n1
        p0 = row // n1
        for o in range(rows.shape[0]):
            c0 = p0 + rows[o, 0]
            c1 = p1 + rows[o, 1]
            k0 = -1 if c0 < 0 else (1 if c0 >= n0 else 0)
            k1 = -1 if c1 < 0 else (1 if c1 >= n1 else 0)
            c0 -= k0 * n0
            c1 -= k1 * n1
            base = (c0 * n1 + c1) * nr
            lo = br if o == 0 else br - 1
            hi = br + 1
            # the row's pieces: wrapped below (image −1), inside the cell, wrapped above (+1)
            for piece in range(3):
                if piece == 0:
                    if lo >= 0:
                        continue
                    f, l, kr = lo + nr, nr - 1, -1
                elif piece == 1:
                    f, l, kr = max(lo, 0), min(hi, nr - 1), 0
                else:
                    if hi < nr:
                        continue
                    f, l, kr = 0, hi - nr, 1
                if dim == 3:
                    kx, ky, kz = k0, k1, kr
                else:
                    kx, ky, kz = k1, kr, 0
                sx = h[0, 0] * kx + h[0, 1] * ky + h[0, 2] * kz
                sy = h[1, 0] * kx + h[1, 1] * ky + h[1, 2] * kz
                sz = h[2, 0] * kx + h[2, 1] * ky + h[2, 2] * kz
                kimg = image_index(kx, ky, kz)
                own = o == 0 and piece == 1
                q_lo = cnt[base + f]
                q_hi = cnt[base + l + 1]
                for m in range(cnt[b], cnt[b + 1]):
                    xi0 = xs[m, 0] - sx
                    xi1 = xs[m, 1] - sy
                    xi2 = xs[m, 2] - sz
                    ri = xs[m, 3] + skin
                    gi = gs[m]
                    start = m + 1 if own else q_lo
                    for m2 in range(start, q_hi):
                        lx = xs[m2, 0] - xi0
                        ly = xs[m2, 1] - xi1
                        lz = xs[m2, 2] - xi2
                        rc = ri + xs[m2, 3]
                        if lx * lx + ly * ly + lz * lz < rc * rc and gi != gs[m2]:
                            i = members[m]
                            j = members[m2]
                            w = r0 + found
                            if w < r1:
                                if i < j:
                                    raw[w, 0] = i
                                    raw[w, 1] = j
                                    raw[w, 2] = kimg
                                else:  # store it the other way round: l -> -l
                                    raw[w, 0] = j
                                    raw[w, 1] = i
                                    raw[w, 2] = 26 - kimg
                            found += 1
    return found


@njit(cache=True, error_model="numpy")
def half_shell_rows(dim):
    """Plane offsets of the rows a bin searches (see ``_search_bins``): its own row first,
    then the rows lexicographically after it (4 in 3D, 1 in 2D)."""
    if dim == 3:
        rows = np.zeros((5, 2), np.int64)
        rows[1, 1] = 1
        for d1 in range(-1, 2):
            rows[3 + d1, 0] = 1
            rows[3 + d1, 1] = d1
    else:
        rows = np.zeros((2, 2), np.int64)
        rows[1, 1] = 1
    return rows


# bins are searched in this many chunks (whatever the thread count, so that the order of
# discovery, and with it every result, is the same for any number of threads)
SEARCH_CHUNKS = 32
MERGE_CHUNK = 512  # pairs per call of the history merge


def _build_pairs(pdat, grp, h, dim, skin, old_ij, old_hist, old_off, new_ij, new_hist, new_off):
    """Rebuild the half pair list (i < j) within r_i + r_j + skin, leaving out pairs of one
    rigid group (grp[i] == grp[j]: two members of a clump), sorted by i (CSR offsets in
    ``new_off``), with the contact history of pairs that were listed before.

    Positions must already be wrapped. History arrays are (HIST_ROWS, capacity). Returns
    the number of pairs found; if that exceeds the capacity of ``new_ij`` nothing past the
    capacity is written and the caller must grow the arrays and build again.

    Compiled twice (``build_pairs`` serial, ``build_pairs_parallel``): the bin search runs
    over fixed chunks of bins, each writing its own segment of the candidate buffer, and the
    history merge runs over the sorted pairs, so both give the same list in the same order.
    """
    n = pdat.shape[0]
    cap = new_ij.shape[0]
    hinv = np.empty((3, 3))
    inverse3(h, hinv)
    rmax = 0.0
    for i in range(n):
        rmax = max(rmax, pdat[i, PR])
    cut = 2.0 * rmax + skin
    nb = np.ones(3, np.int64)
    brute = False
    for a in range(dim):
        nb[a] = max(1, int(face_thickness(h, a) / cut))
        if nb[a] < 3:
            brute = True
    if brute:
        # small or thin cells: test every pair against every periodic image, keep the nearest
        count = np.int64(0)        # typed zeros: a literal 0 would specialise _add_pair
        kzr = 1 if dim == 3 else 0
        for i in range(n):
            new_off[i] = min(count, cap)
            for j in range(i + 1, n):
                best = 1e300
                bk = np.int64(0)
                for kx in range(-1, 2):
                    for ky in range(-1, 2):
                        for kz in range(-kzr, kzr + 1):
                            lx = pdat[j, 0] - pdat[i, 0] + h[0, 0] * kx + h[0, 1] * ky + h[0, 2] * kz
                            ly = pdat[j, 1] - pdat[i, 1] + h[1, 0] * kx + h[1, 1] * ky + h[1, 2] * kz
                            lz = pdat[j, 2] - pdat[i, 2] + h[2, 0] * kx + h[2, 1] * ky + h[2, 2] * kz
                            d2 = lx * lx + ly * ly + lz * lz
                            if d2 < best:
                                best = d2
                                bk = image_index(kx, ky, kz)
                rc = pdat[i, PR] + pdat[j, PR] + skin
                if best < rc * rc and grp[i] != grp[j]:
                    count = _add_pair(i, j, bk, new_ij, count)
        new_off[n] = min(count, cap)
        if count <= cap:
            # np.int64(0), not 0: a literal argument compiles a specialisation of its own
            _carry_history(np.int64(0), count, new_ij, new_hist, old_ij, old_hist, old_off)
        return count

    # a sparse system (a gas, two bodies in a big cell) needs no more bins than particles:
    # coarser bins stay correct, they only hold more candidates
    while nb[0] * nb[1] * nb[2] > max(27, 2 * n):
        a = 0
        for q in range(1, dim):
            if nb[q] > nb[a]:
                a = q
        if nb[a] <= 3:
            break
        nb[a] -= max(1, nb[a] // 4)
        if nb[a] < 3:
            nb[a] = 3
    nbins = nb[0] * nb[1] * nb[2]
    bin_of = np.empty(n, np.int64)
    for i in range(n):
        bi = 0
        for a in range(3):
            s = hinv[a, 0] * pdat[i, 0] + hinv[a, 1] * pdat[i, 1] + hinv[a, 2] * pdat[i, 2]
            b = int(s * nb[a])
            if b < 0:
                b = 0
            elif b >= nb[a]:
                b = nb[a] - 1
            bi = bi * nb[a] + b
        bin_of[i] = bi
    # members[cnt[b]:cnt[b+1]]: the particles of bin b, in index order (a counting sort:
    # two sequential passes, cheaper than any parallel split of them)
    cnt = np.zeros(nbins + 1, np.int64)
    for i in range(n):
        cnt[bin_of[i] + 1] += 1
    for b in range(nbins):
        cnt[b + 1] += cnt[b]
    fill = cnt[:-1].copy()
    members = np.empty(n, np.int64)
    for i in range(n):
        members[fill[bin_of[i]]] = i
        fill[bin_of[i]] += 1
    # the candidates' centres, radii and groups in bin order: the search reads them as
    # streams instead of gathering particle rows
    xs = np.empty((n, 4))
    gs = np.empty(n, np.int64)
    for m in range(n):
        i = members[m]
        xs[m, 0] = pdat[i, 0]
        xs[m, 1] = pdat[i, 1]
        xs[m, 2] = pdat[i, 2]
        xs[m, 3] = pdat[i, PR]
        gs[m] = grp[i]
    # half shell: every pair of bins is visited once, so each pair of particles is tested
    # once
    rows = half_shell_rows(dim)
    # chunks of bins holding about equal numbers of particles; each writes its candidates
    # to a segment of ``raw`` sized by its share of the particles, with headroom
    nch = min(SEARCH_CHUNKS, nbins)
    blo = np.empty(nch + 1, np.int64)
    b = 0
    for c in range(nch):
        while b < nbins and cnt[b] * nch < c * n:
            b += 1
        blo[c] = b
    blo[nch] = nbins
    rcap = cap + cap // 2 + 16 * nch
    seg = np.empty(nch + 1, np.int64)
    for c in range(nch + 1):
        seg[c] = (rcap * cnt[blo[c]]) // max(n, 1)
    raw = np.empty((rcap, 3), np.int32)
    found = np.zeros(nch, np.int64)
    for c in prange(nch):
        found[c] = _search_bins(blo[c], blo[c + 1], nb, dim, rows, cnt, members, xs, gs,
                                h, skin, raw, seg[c], seg[c + 1])
    total = 0
    fits = True
    for c in range(nch):
        total += found[c]
        if found[c] > seg[c + 1] - seg[c]:
            fits = False
    if total > cap:
        return total
    if not fits:
        # one chunk found more than its share: search again in one sweep (same order)
        _search_bins(np.int64(0), nbins, nb, dim, rows, cnt, members, xs, gs, h, skin, raw,
                     np.int64(0), rcap)
        seg[0] = 0
        found[0] = total
        for c in range(1, nch):
            seg[c] = total
            found[c] = 0
    # stable counting sort by i (the order within one i is that of discovery): serial, as
    # the two-pass parallel sort tried cost more than it saved (docs/performance.md)
    for k in range(n + 1):
        new_off[k] = 0
    for c in range(nch):
        for q in range(seg[c], seg[c] + found[c]):
            new_off[raw[q, 0] + 1] += 1
    for k in range(n):
        new_off[k + 1] += new_off[k]
    put = new_off[:n].copy()
    for c in range(nch):
        for q in range(seg[c], seg[c] + found[c]):
            i = raw[q, 0]
            d = put[i]
            new_ij[d, 0] = i
            new_ij[d, 1] = raw[q, 1]
            new_ij[d, 2] = raw[q, 2]
            put[i] = d + 1
    nmerge = (total + MERGE_CHUNK - 1) // MERGE_CHUNK
    for c in prange(nmerge):
        _carry_history(c * MERGE_CHUNK, min(total, (c + 1) * MERGE_CHUNK), new_ij, new_hist,
                       old_ij, old_hist, old_off)
    return total


build_pairs = njit(cache=True, error_model="numpy")(renamed(_build_pairs, "build_pairs"))
# Parallel regions only where the user wrote ``prange``, around the bin search and the
# history merge: the binning and the gather into bin order are O(n) copies (tens of µs
# between rebuilds 40-130 steps apart), and Numba's conversion of ``np.zeros``, ``np.ones``
# and ``.copy()`` into parallel loops of their own made five more parallel regions, each
# outlined and compiled on its own for nothing (docs/performance.md, "DEM cold start").
build_pairs_parallel = njit(parallel=dict(prange=True, numpy=False, setitem=False,
                                          reduction=False, comprehension=False,
                                          inplace_binop=False, stencil=False, fusion=False),
                            cache=True, error_model="numpy")(
    renamed(_build_pairs, "build_pairs_parallel"))


@njit(cache=True, error_model="numpy")
def build_adjacency(pair_ij, npairs, n, adj_off, adj):
    """CSR list of the pairs in which each particle is the second member j.

    (The pairs in which it is i are contiguous already: pair_off[i] .. pair_off[i+1].)
    """
    for k in range(n + 1):
        adj_off[k] = 0
    for q in range(npairs):
        adj_off[pair_ij[q, 1] + 1] += 1
    for k in range(n):
        adj_off[k + 1] += adj_off[k]
    fill = adj_off[:-1].copy()
    for p in range(npairs):
        j = pair_ij[p, 1]
        adj[fill[j]] = p
        fill[j] += 1


def spatial_order(positions: np.ndarray, cell: np.ndarray, nbins: int = 16) -> np.ndarray:
    """Permutation that sorts particles by cell-list bin (better cache locality)."""
    s = np.linalg.solve(cell, positions.T).T % 1.0
    b = np.minimum((s * nbins).astype(np.int64), nbins - 1)
    key = (b[:, 0] * nbins + b[:, 1]) * nbins + b[:, 2]
    return np.argsort(key, kind="stable")


MORTON_BITS = {3: 10, 2: 16}   # bits per axis of the Morton key (2^30 and 2^32 cells)


def morton_order(positions: np.ndarray, cell: np.ndarray, dim: int = 3) -> np.ndarray:
    """Permutation that sorts particles along a Morton (Z-order) curve of their fractional
    coordinates s = H⁻¹x mod 1: particles close in the cell get close indices at every
    scale, in any cell shape (the curve lives in the fractional cube). Ties keep their
    index order, so the result is a function of the positions and the cell only."""
    if dim not in MORTON_BITS:
        raise ValueError(f"dim must be 2 or 3, got {dim!r}")
    bits = MORTON_BITS[dim]
    s = np.linalg.solve(cell, positions.T).T % 1.0
    q = np.minimum((s[:, :dim] * (1 << bits)).astype(np.uint64), (1 << bits) - 1)
    key = np.zeros(len(positions), np.uint64)
    for b in range(bits):
        for a in range(dim):
            key |= ((q[:, a] >> np.uint64(b)) & np.uint64(1)) << np.uint64(dim * b + dim - 1 - a)
    return np.argsort(key, kind="stable")
