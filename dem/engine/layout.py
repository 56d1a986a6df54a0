"""Every packed layout of the engine, in one place.

The Numba kernels exchange flat float64/int arrays; the index names below are the only
place where a row, column or slot is given a meaning. Module-level integers are frozen
into the compiled kernels as constants, so changing one needs no other edit (the Numba
cache notices the source change of the kernels' globals only through their own files:
clear ``__pycache__`` after editing this file).
"""
from __future__ import annotations

from enum import IntEnum

# ---- particle rows (array of structures, one row per particle: ``pdat``) -----------------
PX, PR, PV, PM, PW, PI = 0, 3, 4, 7, 8, 11   # x (0:3), radius, v (4:7), mass, ω (8:11), inertia
PCOLS = 12

# ---- rigid clumps (``dem.engine.clumps``): body rows ``bdat``, member rows ``mdat`` -----
# body: centre X (0:3), fluctuating velocity V (3:6), mass, orientation quaternion
# (w, x, y, z) principal frame -> world (7:11), angular momentum in the body frame (11:14),
# principal moments (14:17), world angular velocity (17:20)
BX, BV, BM, BQ, BL, BI, BW = 0, 3, 6, 7, 11, 14, 17
BCOLS = 20
# member: offset from the centre in the principal frame (0:3), periodic image of its
# centre as integers stored in floats (3:6); a member's sphere is pdat row nfree + m
M_B, M_K = 0, 3
MCOLS = 6
# per-body sums of a step (``bsum``): force (0:3), torque about the centre (3:6) and
# Σ F_m ⊗ a_m (6:15, row major), the correction from member to body branch vectors
BS_F, BS_T, BS_C = 0, 3, 6
BSCOLS = 15
BODY_CHUNK = 64

# ---- packed contact law (``ContactLaw.to_array()``) --------------------------------------
LAW_HERTZ = 0          # 0: linear spring, 1: Hertz–Mindlin
LAW_KN = 1             # constant normal stiffness, N/m
LAW_KN_PER_R = 2       # kn = LAW_KN + LAW_KN_PER_R * r_eff  (PFC-like "kn = E r"), Pa
LAW_KS = 3             # constant tangential stiffness, N/m
LAW_KS_PER_R = 4       # ks = LAW_KS + LAW_KS_PER_R * r_eff, Pa
LAW_ESTAR = 5          # Hertz effective modulus E*, Pa
LAW_GSTAR = 6          # Mindlin effective shear modulus G*, Pa
LAW_MU = 7             # Coulomb friction coefficient
LAW_ZETA_N = 8         # normal dashpot, ratio of critical damping
LAW_ZETA_T = 9         # tangential dashpot, ratio of critical damping
LAW_MU_R = 10          # rolling resistance coefficient (dimensionless, moment cap mu_r*fn*R*)
LAW_KR = 11            # rolling stiffness factor: kr = LAW_KR * ks * R*^2
LAW_SIZE = 12

# ---- per-pair rows (structure of arrays: row = quantity, column = pair) ------------------
# Persistent: the history ``hs`` and the force outputs ``o`` read by the per-particle
# reduction. The gathered inputs ``g`` live only in a per-thread chunk scratch (the chunk
# statistics are summed in the force loop itself, never stored per pair); radii and masses
# are gathered with the positions (same cache lines), which is cheaper than keeping
# per-pair constants in memory.
HIST_ROWS = 9                      # shear force, rolling moment, viscous force (on j)
O_ROWS = 9                         # force on j (0:3), torque on i (3:6), torque on j (6:9)
G_ROWS = 15                        # l (0:3), v_j − v_i incl. affine (3:6), w_i (6:9),
G_RI, G_RJ, G_MSTAR = 12, 13, 14   # w_j (9:12), r_i, r_j, m* = m_i m_j/(m_i + m_j)
PAIR_ROWS = 3                      # pij: i, j, periodic image index (0..26)

# ---- accumulator slots (float64 vector ``acc``) ------------------------------------------
A_STEP, A_TIME, A_KE_T, A_KE_R, A_E_EL, A_D_FRIC, A_D_VISC, A_D_DAMP, A_W = range(9)
A_NC, A_SUMFC, A_SUMFI, A_MAXD2, A_VOL, A_NREB, A_REBUILD, A_NPAIRS = range(9, 17)
A_STRESS = 17          # 9 entries, Love–Weber stress (compression positive), row major
A_VSPREV = 26          # 9 entries, V σ of the previous step (trapezoidal boundary work)
A_STIFF = 35           # 3 entries, (1/V) Σ kn n_a² l_a², Pa
A_SLIP = 38            # contacts at the Coulomb limit (trial shear force above mu f_n)
A_UNBAL = 39           # unbalanced-force ratio  mean|F_i| / mean|f_c|
A_MAXD2_2 = 40         # second-largest |u|² of the non-affine displacements since the build
# locality of the particle order (``Simulation`` reorders the rows along a Morton curve):
A_ORDER_FAR = 41       # fraction of the listed pairs with |i − j| > S_REORDER_WINDOW, last build
A_ORDER_BASE = 42      # that fraction at the first build after the last reorder, or after
                       # reordering was switched on (−1: to be measured at the next build)
A_NREORDER = 43        # reorders so far

A_SIZE = 48

# ---- servo parameter slots (float64 vector ``spar``) -------------------------------------
S_GAIN, S_MAXRATE, S_SMOOTH, S_CONSTP, S_PTARGET = range(5)
S_STOPMODE, S_STOPA, S_STOPB, S_STOPVAL, S_STOPDIR, S_TOLP, S_TOLUNB = range(5, 12)
# reordering: the order has decayed when A_ORDER_FAR > min(S_REORDER_FACTOR · A_ORDER_BASE
# + S_REORDER_MARGIN, S_REORDER_FAR_MAX) (factor 0: never reorder); "far" is |i − j| >
# S_REORDER_WINDOW rows
S_REORDER_FACTOR, S_REORDER_MARGIN, S_REORDER_WINDOW, S_REORDER_FAR_MAX = 12, 13, 14, 15
S_SIZE = 16

# component control modes (``mode`` 3×3 int array)
MODE_RATE, MODE_STRESS, MODE_VOLUME = 0, 1, 2
# stop modes (``spar[S_STOPMODE]``)
STOP_NONE, STOP_NORMAL_STRAIN, STOP_SHEAR_STRAIN, STOP_EQUILIBRIUM = 0, 1, 2, 3

# ---- chunking: fixed chunks make every sum independent of the thread count -----------------
PAIR_CHUNK = 256
PART_CHUNK = 256
NACC = 20  # per-chunk partial sums of the pair loop

# A contact counts as sliding at |f_t| >= SLIP_TOLERANCE · μ f_n in the microstructure
# measures (seed 004's slip coordination); the constant lives with them (pure numpy)
from ..micro._checks import SLIP_TOLERANCE  # noqa: E402,F401


class StepStatus(IntEnum):
    """What a call of the step kernel reports (it never raises)."""
    DONE = 0            #: all requested steps taken
    PAIR_CAPACITY = 1   #: the pair arrays are too small: grow them and call again
    STOPPED = 2         #: the stop condition (``until``) was met
    NON_FINITE = 3      #: the state became non-finite; the step is not taken further
    REORDER = 4         #: a list rebuild is due and the particle order has decayed: reorder
                        #: the rows (``Simulation``) and call again; the step is not taken


# plain ints for the kernels (Numba freezes globals; an IntEnum works too, ints are simplest)
ST_DONE = int(StepStatus.DONE)
ST_PAIR_CAPACITY = int(StepStatus.PAIR_CAPACITY)
ST_STOPPED = int(StepStatus.STOPPED)
ST_NON_FINITE = int(StepStatus.NON_FINITE)
ST_REORDER = int(StepStatus.REORDER)
