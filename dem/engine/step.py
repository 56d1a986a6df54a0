"""The time-stepping kernel: many steps per call, all in Numba.

One call of ``advance`` runs up to ``nsteps`` steps of

1. neighbour-list rebuild when the skin criterion says so (binning, bin search and history
   merge parallel over fixed chunks: ``pairs.build_pairs_parallel``, the same list in the
   same order as the serial build); before it, a ``REORDER`` status when the
   particle order has decayed (``Simulation`` then reorders the rows along a Morton curve);
2. pair forces — parallel over fixed chunks of pairs, each pair writing its own row, so
   there are no races; the chunk partial sums (stress, energies, counts) are added in a
   fixed order, so the result does not depend on the number of threads;
3. per-particle reduction of the pair forces through a CSR adjacency list fused with the
   leapfrog update of translation and rotation, Cundall local damping, and the affine
   motion x ← (I + L dt) x + v' dt (velocities are fluctuations about the affine field);
4. the cell servo, which sets the velocity gradient L for the next step;
5. the cell update H ← (I + L dt) H and the energy audit.

Rigid clumps (``dem.engine.clumps``) add two body loops when there are any: after the pair
forces, the members' forces are reduced and summed into each body's force and torque (and
the stress is corrected to body-centre branch vectors, before the servo reads it); after the
sphere update, each body is integrated and its members are placed. Free spheres are the
first rows of ``pdat`` and members the last, so the sphere loop only changes its bound.

The energy audit is consistent with the leapfrog scheme: kinetic energy at step n is
½ m v_{n−½}·v_{n+½} and boundary work is the trapezoidal rule on V σ : L, which makes the
balance exact for linear springs apart from contact onset/release within a step.

The kernel is called as ``kernel(nsteps, cfg, gs, st)``: ``cfg`` a :class:`StepConfig` (the
scalars and the packed law), ``gs`` the per-thread scratch of the pair gather, ``st`` the
engine's arrays as ``EngineState.as_kernel_tuple()``; both tuples are unpacked into locals
at the top of ``_advance``, so the loops read the arrays as before.

It returns a ``layout.StepStatus`` code (done, pair capacity exceeded: grow and call again,
stop condition met, non-finite state) instead of raising.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np
from numba import int64, njit, prange, uint64

from .cell import inverse3
from .clumps import body_loads, free_rotation, place_members, quat_matrix, wrap_bodies
from .contact import law_kind, pair_loops, LAW_KINDS
from .layout import (A_ORDER_BASE, A_ORDER_FAR, S_REORDER_FACTOR, S_REORDER_FAR_MAX,
                     S_REORDER_MARGIN, S_REORDER_WINDOW, ST_REORDER, A_D_DAMP, A_D_FRIC, A_D_VISC, A_E_EL, A_KE_R, A_KE_T, A_MAXD2, A_MAXD2_2,
                     A_NC, A_NPAIRS, A_NREB, A_REBUILD, A_SLIP, A_STEP, A_STIFF, A_STRESS,
                     A_SUMFC, A_SUMFI, A_TIME, A_UNBAL, A_VOL, A_VSPREV, A_W, G_MSTAR, G_RI, G_RJ,
                     LAW_MU_R, NACC, PAIR_CHUNK, PART_CHUNK, PI, PM,
                     PR, PV, PW, ST_DONE, ST_NON_FINITE, ST_PAIR_CAPACITY, ST_STOPPED,
                     BODY_CHUNK, BM, BQ, BL, BI, BW, BV, BX, BS_F, BS_T, BS_C)
from .pairs import (build_pairs, build_pairs_parallel, build_adjacency, image_shifts,
                    wrap_positions)
from .threads import renamed
from .servo import servo_rates, stop_reached



@njit(cache=True)
def _no_thread():
    return 0


# rebound for each compilation of the step kernel (``kernel`` at the end of the module)
_thread_id = _no_thread
# the pair loops of one kind of law: frictional, frictionless (``contact.pair_loops``)
contact_forces = frictionless_forces = rolling_moments = None
_DAMPED = False                            # that law has dashpots
_ROLLING = False                           # and rolling resistance (μ_r > 0)
_BODIES = True                             # the packing has rigid clumps


@njit(cache=True, error_model="numpy")
def _leapfrog(f, v, im_dt, damp):
    """One velocity component: Cundall local damping (a fraction ``damp`` of |f| against
    the mid-step velocity estimate), the leapfrog update, and the terms of the energy
    audit: v·v_new (kinetic energy ½ m v_{n−½}·v_{n+½}, times 2/m) and the damping work
    −f_d (v + v_new) (times 2/dt)."""
    fd = -damp * abs(f) * math.copysign(1.0, v + 0.5 * f * im_dt)
    vn = v + (f + fd) * im_dt
    return vn, v * vn, -fd * (v + vn)


@njit(cache=True, inline="always")
def _top2(first, second, x):
    """The two largest of (first >= second) and x."""
    if x > first:
        return x, first
    return first, max(second, x)


@njit(cache=True, error_model="numpy", inline="always")
def _reduce(i, o, pair_off, adj_off, adj, frc):
    """Net force and torque on sphere i from the pair outputs: −(force on j) of the pairs
    where it is i (contiguous), + force on j where it is j (CSR ``adj``); stored in frc[i]."""
    fx = 0.0
    fy = 0.0
    fz = 0.0
    tx = 0.0
    ty = 0.0
    tz = 0.0
    # unsigned indices spare Numba's negative-index wraparound on every load
    for p in range(uint64(pair_off[i]), uint64(pair_off[i + 1])):
        fx -= o[0, p]
        fy -= o[1, p]
        fz -= o[2, p]
        tx += o[3, p]
        ty += o[4, p]
        tz += o[5, p]
    for e in range(uint64(adj_off[i]), uint64(adj_off[i + 1])):
        p = uint64(adj[e])
        fx += o[0, p]
        fy += o[1, p]
        fz += o[2, p]
        tx += o[6, p]
        ty += o[7, p]
        tz += o[8, p]
    frc[i, 0] = fx
    frc[i, 1] = fy
    frc[i, 2] = fz
    frc[i, 3] = tx
    frc[i, 4] = ty
    frc[i, 5] = tz
    return fx, fy, fz, tx, ty, tz


@njit(cache=True, error_model="numpy")
def _move_chunk(c, nfree, o, pair_off, adj_off, adj, frc, inv, pdat, disp, lgrad, dt, damp,
                out):
    """The particles of chunk ``c`` (``PART_CHUNK`` rows): reduce their pair forces
    (``_reduce``), integrate (``_leapfrog``) and move them with the cell's velocity gradient;
    ``out`` gets the chunk's kinetic energies, damping work, force sum and two largest
    squared displacements. One compilation serves both step kernels."""
    i0 = c * PART_CHUNK
    i1 = min(nfree, i0 + PART_CHUNK)
    l00, l01, l02 = lgrad[0, 0], lgrad[0, 1], lgrad[0, 2]
    l10, l11, l12 = lgrad[1, 0], lgrad[1, 1], lgrad[1, 2]
    l20, l21, l22 = lgrad[2, 0], lgrad[2, 1], lgrad[2, 2]
    ket = ker = dd = sumf = dmax = dsec = 0.0
    for ii in range(i1 - i0):
        i = uint64(i0) + uint64(ii)
        fx, fy, fz, tx, ty, tz = _reduce(i, o, pair_off, adj_off, adj, frc)
        sumf += math.sqrt(fx * fx + fy * fy + fz * fz)
        imdt = inv[i, 0] * dt
        iidt = inv[i, 1] * dt
        m = pdat[i, PM]
        mi = pdat[i, PI]
        x0 = pdat[i, 0]
        x1 = pdat[i, 1]
        x2 = pdat[i, 2]
        vx, kx, dx = _leapfrog(fx, pdat[i, PV], imdt, damp)
        vy, ky, dy = _leapfrog(fy, pdat[i, PV + 1], imdt, damp)
        vz, kz, dz = _leapfrog(fz, pdat[i, PV + 2], imdt, damp)
        wx, rx, ex = _leapfrog(tx, pdat[i, PW], iidt, damp)
        wy, ry, ey = _leapfrog(ty, pdat[i, PW + 1], iidt, damp)
        wz, rz, ez = _leapfrog(tz, pdat[i, PW + 2], iidt, damp)
        ket += m * (kx + ky + kz)
        ker += mi * (rx + ry + rz)
        dd += dx + dy + dz + ex + ey + ez
        pdat[i, PV] = vx
        pdat[i, PV + 1] = vy
        pdat[i, PV + 2] = vz
        pdat[i, PW] = wx
        pdat[i, PW + 1] = wy
        pdat[i, PW + 2] = wz
        ux = disp[i, 0] + vx * dt
        uy = disp[i, 1] + vy * dt
        uz = disp[i, 2] + vz * dt
        disp[i, 0] = ux
        disp[i, 1] = uy
        disp[i, 2] = uz
        d2 = ux * ux + uy * uy + uz * uz
        pdat[i, 0] = x0 + ((l00 * x0 + l01 * x1 + l02 * x2) + vx) * dt
        pdat[i, 1] = x1 + ((l10 * x0 + l11 * x1 + l12 * x2) + vy) * dt
        pdat[i, 2] = x2 + ((l20 * x0 + l21 * x1 + l22 * x2) + vz) * dt
        dmax, dsec = _top2(dmax, dsec, d2)
    out[0] = 0.5 * ket
    out[1] = 0.5 * ker
    out[2] = 0.5 * dt * dd
    out[3] = sumf
    out[4] = dmax
    out[5] = dsec


@njit(cache=True, error_model="numpy")
def _gather(p0, p1, g, pij, pdat, table, lgrad, frictional, damped):
    """Pairs p0..p1−1 into the chunk scratch ``g`` (column q = p − p0): branch vector
    (0:3), relative velocity with the affine part (3:6), both spins (6:12, for a
    frictional loop only), both radii and, with dashpots, the reduced mass. ``damped`` is a
    run-time switch here, not a compile-time one as in the force loops: one compilation
    serves every law, for one predictable branch per pair."""
    l00, l01, l02 = lgrad[0, 0], lgrad[0, 1], lgrad[0, 2]
    l10, l11, l12 = lgrad[1, 0], lgrad[1, 1], lgrad[1, 2]
    l20, l21, l22 = lgrad[2, 0], lgrad[2, 1], lgrad[2, 2]
    # unsigned indices spare the negative-index wraparound of every load (the gather is a
    # quarter of the step)
    for qq in range(p1 - p0):
        q = uint64(qq)
        p = uint64(p0) + q
        i = uint64(pij[p, 0])
        j = uint64(pij[p, 1])
        k = uint64(pij[p, 2])
        lx = pdat[j, 0] - pdat[i, 0] + table[k, 0]
        ly = pdat[j, 1] - pdat[i, 1] + table[k, 1]
        lz = pdat[j, 2] - pdat[i, 2] + table[k, 2]
        g[0, q] = lx
        g[1, q] = ly
        g[2, q] = lz
        g[3, q] = pdat[j, PV] - pdat[i, PV] + l00 * lx + l01 * ly + l02 * lz
        g[4, q] = pdat[j, PV + 1] - pdat[i, PV + 1] + l10 * lx + l11 * ly + l12 * lz
        g[5, q] = pdat[j, PV + 2] - pdat[i, PV + 2] + l20 * lx + l21 * ly + l22 * lz
        if frictional:   # a frictionless loop does not read the spins
            g[6, q] = pdat[i, PW]
            g[7, q] = pdat[i, PW + 1]
            g[8, q] = pdat[i, PW + 2]
            g[9, q] = pdat[j, PW]
            g[10, q] = pdat[j, PW + 1]
            g[11, q] = pdat[j, PW + 2]
        g[G_RI, q] = pdat[i, PR]
        g[G_RJ, q] = pdat[j, PR]
        if damped:
            g[G_MSTAR, q] = pdat[i, PM] * pdat[j, PM] / (pdat[i, PM] + pdat[j, PM])


@njit(cache=True, error_model="numpy")
def _install_pairs(cnt, n, pij, hs, pair_off, adj_off, adj, new_ij, scratch, new_off, acc,
                   spar, disp, hbuild, h):
    """Make the rebuilt list (``cnt`` pairs in ``new_ij``, ``new_off``, their merged history in
    ``scratch``) the current one: copy it in, build the adjacency, reset the displacements
    since the build and keep the cell it was built in; book the rebuild and the locality of
    the particle order (``acc``); ``n`` particles."""
    for p in range(cnt):
        for q in range(3):
            pij[p, q] = new_ij[p, q]
        for q in range(hs.shape[0]):
            hs[q, p] = scratch[q, p]
    for i in range(n + 1):
        pair_off[i] = new_off[i]
    build_adjacency(pij, cnt, n, adj_off, adj)
    acc[A_NPAIRS] = cnt
    acc[A_REBUILD] = 0.0
    acc[A_NREB] += 1.0
    acc[A_MAXD2] = 0.0
    acc[A_MAXD2_2] = 0.0
    # the locality of the order: pairs whose rows lie far apart (an integer count,
    # so the same for any thread count)
    if spar[S_REORDER_FACTOR] > 0.0:
        win = spar[S_REORDER_WINDOW]
        nfar = 0
        for p in range(cnt):
            if pij[p, 1] - pij[p, 0] > win:
                nfar += 1
        acc[A_ORDER_FAR] = nfar / max(cnt, 1)
        if acc[A_ORDER_BASE] < 0.0:
            acc[A_ORDER_BASE] = acc[A_ORDER_FAR]
    for i in range(n):
        disp[i, 0] = 0.0
        disp[i, 1] = 0.0
        disp[i, 2] = 0.0
    for a in range(3):
        for b in range(3):
            hbuild[a, b] = h[a, b]


@njit(cache=True, error_model="numpy")
def _book_contacts(tot, acc, lgrad, dt):
    """The step's contact sums ``tot`` (the chunk sums added up) into the accumulators:
    Love–Weber stress, elastic energy, friction and viscous dissipation, contact count and
    force sum, stiffness, slip, and the boundary work of the last interval."""
    vol = acc[A_VOL]
    for q in range(9):
        acc[A_STRESS + q] = tot[q] / vol
    acc[A_E_EL] = tot[9]
    acc[A_D_FRIC] += tot[10]
    acc[A_D_VISC] += tot[11]
    acc[A_NC] = tot[12]
    acc[A_SUMFC] = tot[13]
    for a in range(3):
        acc[A_STIFF + a] = tot[14 + a] / vol
    acc[A_SLIP] = tot[17]
    # boundary work over the last interval, trapezoidal: -(Vσ_prev + Vσ)/2 : L_prev dt
    w = 0.0
    for a in range(3):
        for b in range(3):
            w -= 0.5 * (acc[A_VSPREV + 3 * a + b] + tot[3 * a + b]) * lgrad[a, b] * dt
            acc[A_VSPREV + 3 * a + b] = tot[3 * a + b]
    if acc[A_STEP] > 0:
        acc[A_W] += w


@njit(cache=True, error_model="numpy")
def _book_motion(cpart, cbody, nmoving, acc):
    """The chunk sums of the free particles (``cpart``) and of the clumps (``cbody``) into
    the accumulators, bodies first (a fixed order: the same sums for any thread count):
    kinetic energies, damping work, unbalanced force over ``nmoving`` movers and the two
    largest squared displacements since the build."""
    ket = ker = dd = sumf = dmax = dsec = 0.0
    for rows in (cbody, cpart):
        for c in range(rows.shape[0]):
            ket += rows[c, 0]
            ker += rows[c, 1]
            dd += rows[c, 2]
            sumf += rows[c, 3]
            dmax, dsec = _top2(dmax, dsec, rows[c, 4])
            dmax, dsec = _top2(dmax, dsec, rows[c, 5])
    acc[A_KE_T] = ket
    acc[A_KE_R] = ker
    acc[A_D_DAMP] += dd
    acc[A_SUMFI] = sumf
    acc[A_MAXD2] = dmax
    acc[A_MAXD2_2] = dsec
    if acc[A_NC] > 0 and acc[A_SUMFC] > 0:
        acc[A_UNBAL] = (sumf / nmoving) / (acc[A_SUMFC] / acc[A_NC])
    else:
        acc[A_UNBAL] = 1.0


@njit(cache=True, error_model="numpy", inline="always")
def _cell_after(h, lgrad, dt, out):
    """The cell one step on, h + L h dt, into ``out`` (3 × 3)."""
    for a in range(3):
        for b in range(3):
            s = h[a, b]
            for k in range(3):
                s += lgrad[a, k] * h[k, b] * dt
            out[a, b] = s


@njit(cache=True, error_model="numpy")
def _advance_cell(h, lgrad, dt, dim, tmp, acc):
    """The cell over one step, h ← h + L h dt (``tmp``: 3 × 3 scratch), its volume, the
    step count and the time."""
    _cell_after(h, lgrad, dt, tmp)
    for a in range(3):
        for b in range(3):
            h[a, b] = tmp[a, b]
    if dim == 3:
        acc[A_VOL] = abs(h[0, 0] * (h[1, 1] * h[2, 2] - h[1, 2] * h[2, 1])
                         - h[0, 1] * (h[1, 0] * h[2, 2] - h[1, 2] * h[2, 0])
                         + h[0, 2] * (h[1, 0] * h[2, 1] - h[1, 1] * h[2, 0]))
    else:
        acc[A_VOL] = abs(h[0, 0] * h[1, 1] - h[0, 1] * h[1, 0])
    acc[A_STEP] += 1.0
    acc[A_TIME] += dt


class StepConfig(NamedTuple):
    """The scalars of one kernel call (SI units), passed to ``_advance`` as one tuple."""
    dim: int            # 2 or 3
    dt: float           # time step, s
    skin: float         # Verlet skin, m
    damp: float         # Cundall local damping, [0, 1)
    frictional: bool    # run the frictional force loop (see ``kernel``)
    lp: tuple           # the packed contact law (``ContactLaw.to_array``), floats

    @classmethod
    def of(cls, dim, dt, skin, damp, frictional, lp) -> "StepConfig":
        """With each field of the one type the compiled kernels take (a bool where a
        numpy bool came, a float where an int came), so that no call types a new
        specialisation of the kernel."""
        return cls(int(dim), float(dt), float(skin), float(damp), bool(frictional),
                   tuple(float(x) for x in lp))


def _advance(nsteps, cfg, gs, st):
    # cfg: a ``StepConfig``; gs: per-thread gather scratch (n_threads, G_ROWS, PAIR_CHUNK);
    # st: ``EngineState.as_kernel_tuple()``, the engine's arrays by name. Both are unpacked
    # here, once per call, so that the loops below (and the parallel regions Numba outlines
    # from them) read plain local arrays and scalars, as they did when each was a parameter.
    dim = cfg.dim
    dt = cfg.dt
    skin = cfg.skin
    damp = cfg.damp
    frictional = cfg.frictional
    lp = cfg.lp
    pdat = st.pdat
    inv = st.inv
    frc = st.frc
    disp = st.disp
    pij = st.pij
    hs = st.hs
    o = st.o
    adj = st.adj
    pair_off = st.pair_off
    adj_off = st.adj_off
    new_ij = st.new_ij
    new_off = st.new_off
    h = st.h
    hstart = st.hstart
    hbuild = st.hbuild
    lgrad = st.lgrad
    mode = st.mode
    target = st.target
    rate = st.rate
    spar = st.spar
    acc = st.acc
    grp = st.grp
    bdat = st.bdat
    mdat = st.mdat
    boff = st.boff
    bsum = st.bsum
    n = pdat.shape[0]
    nb = bdat.shape[0]
    nfree = n - mdat.shape[0]
    table = np.empty((27, 3))
    hb_inv = np.empty((3, 3))
    tmp = np.empty((3, 3))
    rmax = 0.0
    for i in range(n):
        rmax = max(rmax, pdat[i, PR])
    lmax = 2.0 * rmax + skin
    rolling = _ROLLING
    damped = _DAMPED
    # a compile-time constant: Numba prunes the body loops (and their parallel regions)
    # from the compilations for spheres only
    bodies = _BODIES
    nchunk_part = (nfree + PART_CHUNK - 1) // PART_CHUNK
    nchunk_body = (nb + BODY_CHUNK - 1) // BODY_CHUNK
    cbody = np.empty((nchunk_body, 8))
    rots = np.empty((max(nchunk_body, 1), 3, 3))
    hn = np.empty((3, 3))
    # scratch allocated once per call: an np.zeros inside the step loop would become a
    # parallel region of its own, each costing a thread wake-up
    cpart = np.empty((nchunk_part, 8))
    cacc_all = np.empty((new_ij.shape[0] // PAIR_CHUNK + 1, NACC))
    tot = np.empty(NACC)
    for step in range(nsteps):
        # ---- neighbour list -------------------------------------------------------
        inverse3(hbuild, hb_inv)
        fnorm = 0.0
        for a in range(3):
            for b in range(3):
                s = 0.0
                for q in range(3):
                    s += h[a, q] * hb_inv[q, b]
                if a == b:
                    s -= 1.0
                fnorm += s * s
        # a pair's gap has closed by at most |u_i| + |u_j| (non-affine displacements since the
        # build) plus the affine part: the two largest |u| bound the first term — not twice the
        # largest, which one rattler makes far too cautious (settling: a rebuild every 19 steps)
        umax = math.sqrt(acc[A_MAXD2]) + math.sqrt(acc[A_MAXD2_2])
        if acc[A_REBUILD] > 0.0 or umax + math.sqrt(fnorm) * lmax > skin:
            # a rebuild is due: first, if the particle order has decayed since its baseline
            # (or is far from local in any case), hand back so that ``Simulation`` reorders
            # the rows; the rebuild then runs on the new order. After a reorder the
            # baseline is unset (< 0), so the next call rebuilds rather than asking again.
            if spar[S_REORDER_FACTOR] > 0.0 and acc[A_ORDER_BASE] >= 0.0 and (
                    acc[A_ORDER_FAR] > min(spar[S_REORDER_FACTOR] * acc[A_ORDER_BASE]
                                           + spar[S_REORDER_MARGIN], spar[S_REORDER_FAR_MAX])):
                return ST_REORDER
            hinv = np.empty((3, 3))
            inverse3(h, hinv)
            wrap_positions(pdat, h, hinv, dim)
            if bodies:
                wrap_bodies(bdat, mdat, boff, pdat, nfree, h, hinv, dim, rots[0])
            npairs_old = int(acc[A_NPAIRS])
            scratch = np.empty_like(hs)  # transient: the merged history
            cnt = build_pairs(pdat, grp, h, dim, skin, pij, hs, pair_off, new_ij, scratch,
                              new_off)
            if cnt > new_ij.shape[0]:
                # keep the rebuild pending; A_REBUILD carries the capacity needed
                acc[A_NPAIRS] = npairs_old
                acc[A_REBUILD] = float(cnt)
                return ST_PAIR_CAPACITY
            _install_pairs(cnt, n, pij, hs, pair_off, adj_off, adj, new_ij, scratch, new_off,
                           acc, spar, disp, hbuild, h)
        npairs = int(acc[A_NPAIRS])
        image_shifts(h, table)

        # ---- pair forces ------------------------------------------------------------
        nchunk = (npairs + PAIR_CHUNK - 1) // PAIR_CHUNK
        cacc = cacc_all[:nchunk]
        for c in prange(nchunk):
            p0 = c * PAIR_CHUNK
            p1 = min(npairs, p0 + PAIR_CHUNK)
            # this thread's scratch: the thread id is read here, in the parallel region,
            # never in a function it calls (see ``kernel``)
            g = gs[_thread_id()]
            _gather(p0, p1, g, pij, pdat, table, lgrad, frictional, damped)
            if frictional:
                contact_forces(lp, dt, p0, p1, g, hs, o, cacc[c])
            else:
                frictionless_forces(lp, dt, p0, p1, g, hs, o, cacc[c])
            if rolling:
                rolling_moments(lp, dt, p0, p1, g, hs, o, cacc[c])
        for q in range(NACC):
            tot[q] = 0.0
        for c in range(nchunk):
            for q in range(NACC):
                tot[q] += cacc[c, q]
        if bodies:
            # members: reduce their pair forces, sum them per body
            for c in prange(nchunk_body):
                for b in range(c * BODY_CHUNK, min(nb, (c + 1) * BODY_CHUNK)):
                    for mm in range(boff[b], boff[b + 1]):
                        _reduce(nfree + mm, o, pair_off, adj_off, adj, frc)
                    body_loads(b, nfree, bdat, mdat, boff, frc, bsum, rots[c])
            # Love–Weber with body-centre branch vectors (fixed order: thread-independent)
            for b in range(nb):
                for q in range(9):
                    tot[q] -= bsum[b, BS_C + q]
        _book_contacts(tot, acc, lgrad, dt)

        # ---- servo: velocity gradient for the interval n -> n+1 ---------------------
        tg = servo_rates(acc, lgrad, mode, target, rate, spar, dim, dt)
        l00, l01, l02 = lgrad[0, 0], lgrad[0, 1], lgrad[0, 2]
        l10, l11, l12 = lgrad[1, 0], lgrad[1, 1], lgrad[1, 2]
        l20, l21, l22 = lgrad[2, 0], lgrad[2, 1], lgrad[2, 2]

        # ---- reduce forces per particle and integrate -------------------------------
        for c in prange(nchunk_part):
            # int64: the parallel loop's index is unsigned, a serial one's signed; one type,
            # one compilation of the chunk function
            _move_chunk(int64(c), nfree, o, pair_off, adj_off, adj, frc, inv, pdat, disp,
                        lgrad, dt, damp, cpart[c])
        if bodies:
            _cell_after(h, lgrad, dt, hn)
            for c in prange(nchunk_body):
                rot = rots[c]
                ket = ker = dd = sumf = dmax = dsec = 0.0
                for b in range(c * BODY_CHUNK, min(nb, (c + 1) * BODY_CHUNK)):
                    fx = bsum[b, BS_F]
                    fy = bsum[b, BS_F + 1]
                    fz = bsum[b, BS_F + 2]
                    sumf += math.sqrt(fx * fx + fy * fy + fz * fz)
                    mb = bdat[b, BM]
                    imdt = dt / mb
                    x0 = bdat[b, BX]
                    x1 = bdat[b, BX + 1]
                    x2 = bdat[b, BX + 2]
                    vx, kx, dx = _leapfrog(fx, bdat[b, BV], imdt, damp)
                    vy, ky, dy = _leapfrog(fy, bdat[b, BV + 1], imdt, damp)
                    vz, kz, dz = _leapfrog(fz, bdat[b, BV + 2], imdt, damp)
                    ket += mb * (kx + ky + kz)
                    dd += dx + dy + dz
                    bdat[b, BV] = vx
                    bdat[b, BV + 1] = vy
                    bdat[b, BV + 2] = vz
                    bdat[b, BX] = x0 + ((l00 * x0 + l01 * x1 + l02 * x2) + vx) * dt
                    bdat[b, BX + 1] = x1 + ((l10 * x0 + l11 * x1 + l12 * x2) + vy) * dt
                    bdat[b, BX + 2] = x2 + ((l20 * x0 + l21 * x1 + l22 * x2) + vz) * dt
                    # kick in the body frame at q_n (leapfrog in angular momentum), then
                    # the free-rotation drift of q and L_b over dt
                    quat_matrix(bdat[b, BQ], bdat[b, BQ + 1], bdat[b, BQ + 2], bdat[b, BQ + 3], rot)
                    tx = bsum[b, BS_T]
                    ty = bsum[b, BS_T + 1]
                    tz = bsum[b, BS_T + 2]
                    for k in range(3):
                        tb = rot[0, k] * tx + rot[1, k] * ty + rot[2, k] * tz
                        ik = bdat[b, BI + k]
                        wk, rk, ek = _leapfrog(tb, bdat[b, BL + k] / ik, dt / ik, damp)
                        ker += ik * rk
                        dd += ek
                        bdat[b, BL + k] = ik * wk
                    free_rotation(bdat, b, dt)
                    quat_matrix(bdat[b, BQ], bdat[b, BQ + 1], bdat[b, BQ + 2], bdat[b, BQ + 3], rot)
                    w0 = bdat[b, BL] / bdat[b, BI]
                    w1 = bdat[b, BL + 1] / bdat[b, BI + 1]
                    w2 = bdat[b, BL + 2] / bdat[b, BI + 2]
                    for a in range(3):
                        bdat[b, BW + a] = rot[a, 0] * w0 + rot[a, 1] * w1 + rot[a, 2] * w2
                    # non-affine displacement of each member: x_new − x_old − L x_old dt
                    for mm in range(boff[b], boff[b + 1]):
                        i = nfree + mm
                        y0 = pdat[i, 0]
                        y1 = pdat[i, 1]
                        y2 = pdat[i, 2]
                        disp[i, 0] -= y0 + (l00 * y0 + l01 * y1 + l02 * y2) * dt
                        disp[i, 1] -= y1 + (l10 * y0 + l11 * y1 + l12 * y2) * dt
                        disp[i, 2] -= y2 + (l20 * y0 + l21 * y1 + l22 * y2) * dt
                    place_members(b, nfree, bdat, mdat, boff, pdat, hn, lgrad, rot)
                    for mm in range(boff[b], boff[b + 1]):
                        i = nfree + mm
                        ux = disp[i, 0] + pdat[i, 0]
                        uy = disp[i, 1] + pdat[i, 1]
                        uz = disp[i, 2] + pdat[i, 2]
                        disp[i, 0] = ux
                        disp[i, 1] = uy
                        disp[i, 2] = uz
                        d2 = ux * ux + uy * uy + uz * uz
                        dmax, dsec = _top2(dmax, dsec, d2)
                cbody[c, 0] = 0.5 * ket
                cbody[c, 1] = 0.5 * ker
                cbody[c, 2] = 0.5 * dt * dd
                cbody[c, 3] = sumf
                cbody[c, 4] = dmax
                cbody[c, 5] = dsec
        _book_motion(cpart, cbody, nfree + nb, acc)
        # ---- cell --------------------------------------------------------------------
        _advance_cell(h, lgrad, dt, dim, tmp, acc)
        if not math.isfinite(acc[A_KE_T] + acc[A_KE_R] + acc[A_E_EL]):
            return ST_NON_FINITE
        if stop_reached(acc, h, hstart, mode, tg, spar, dim):
            return ST_STOPPED
    return ST_DONE


# One source, compiled per (serial | parallel, kind of law, clumps or not): the serial
# compilation avoids waking threads for small systems or single-thread runs, and both give
# bit-identical results (the chunking is the same); the law's kind and dashpot switch are
# compile-time constants so that the force loop computes only what its law needs
# (``contact.pair_loops``), and so is rolling resistance (a law without it compiles no
# rolling loop; a run that adds it to a prepared sample compiles a second kernel). Friction
# is a run-time switch between two force loops compiled
# into the one kernel (the frictionless one, without spins, tangential springs and torques,
# is cheaper per step): a frictionless compaction and the frictional test after it share
# one compilation of the step, which is most of the compile time (docs/performance.md,
# "DEM cold start"); only the force loops, a small part, are compiled twice. A kernel
# without clumps has no body loops. Each compilation is made when first asked for, so a
# user of one law compiles one kernel (the parallel one where ``Simulation`` shares the steps
# between threads: it runs that one on one thread too); the Numba cache keeps them.
# The serial one must not call numba.get_thread_id: outside a parallel compilation that
# call binds the address of the threading layer's function into the code, and a kernel
# loaded from the on-disk cache in another process then jumps to a stale address and
# crashes (seen with every layer, Numba 0.68.1).
_kernels = {}


def kernel(parallel: bool, lp, bodies: bool = False):
    """The step kernel (``_advance``) compiled for the packed law ``lp`` (its kind and
    dashpot switch: ``contact.law_kind``; whether it has rolling resistance, μ_r > 0: a
    compilation without the rolling loop must not be given a law with it), parallel or
    serial, with or without the loops of
    rigid clumps (``bodies``: the state has clump bodies; a compilation without them must be
    given none). Its ``StepConfig.frictional`` picks the force loop: the frictional one for a
    law with μ > 0 or rolling resistance, and once after friction is removed (μ = 0 caps
    every shear force to zero: the same forces, but stored shear histories are released
    and their energy booked as slip work); else the frictionless one."""
    kind, damped, _ = law_kind(lp)
    rolling = bool(lp[LAW_MU_R] > 0.0)
    key = (bool(parallel), kind, damped, rolling, bool(bodies))
    if key not in _kernels:
        forces, moments = pair_loops(kind, damped, True)
        frictionless, _ = pair_loops(kind, damped, False)
        name = ("advance_" + ("parallel_" if parallel else "serial_") + LAW_KINDS[kind]
                + ("_damped" if damped else "") + ("_rolling" if rolling else "")
                + ("_clumps" if bodies else ""))
        if parallel:
            extra = dict(_thread_id=numba.get_thread_id, build_pairs=build_pairs_parallel)
        else:
            extra = dict(_thread_id=_no_thread)
        _kernels[key] = njit(parallel=bool(parallel), cache=True, error_model="numpy")(
            renamed(_advance, name, contact_forces=forces, frictionless_forces=frictionless,
                    rolling_moments=moments, _DAMPED=damped, _ROLLING=rolling,
                    _BODIES=bool(bodies), **extra))
    return _kernels[key]
