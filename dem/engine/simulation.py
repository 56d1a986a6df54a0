"""Python-level simulation object: set-up checks, control, running.

``Simulation`` is put together from three parts: this module (construction and its checks,
control of the cell, ``run`` with the choice of compilation and the reordering of rows),
``dem.engine.measures`` (``Measures``: the read-only observations — stress, strain,
coordination, energy, contacts ...) and ``dem.engine.checkpoint`` (``Checkpoints``: save and
load). ``ServoSettings`` lives with the servo in ``dem.engine.servo``.

Conventions
-----------
* SI units. 2D: disks of unit thickness in the x–y plane (see ``dem.bodies``).
* Stress (``Simulation.stress``) is the Love–Weber stress σ = (1/V) Σ_c f_c ⊗ l_c with f_c
  the force that particle i exerts on j and l_c the branch vector i → j: *compression
  positive*, like every soil-mechanics quantity of the DEM-facing API, and strain rates
  given to ``control`` are compression positive too (a positive axial strain rate shortens
  the cell). Internally the cell moves by the continuum velocity gradient L = −(that rate).
* Shear components (``"12"``, ``"13"``, ``"23"``) are engineering shear rates γ̇ with
  simple-shear kinematics: only L[a, b] is set (a < b), so principal axes rotate.
"""
from __future__ import annotations

import math
import time as _time

import numpy as np
import numba

from . import layout as K
from . import step as _step
from . import threads as _threads
from .bodies import Particles
from .checkpoint import Checkpoints
from .clumps import Clumps, body_arrays, split_spherical
from .cell import validate as _validate_cell, volume as _volume
from .contact import ContactLaw, law_kind
from .layout import (LAW_ZETA_N, LAW_ZETA_T, G_ROWS, PCOLS, PR, PV, PM, PW, PI,
                     StepStatus)
from .measures import Measures
from .pairs import morton_order, spatial_order
from .servo import ServoSettings
from .state import EngineState

from grainlaw.constitutive.paths import COMPONENT_INDEX as COMPONENTS, COMPONENTS_2D  # noqa: E402
# Stability limit as a fraction of the critical step min √(m/k): a particle in a dense
# packing has several contacts, so its fastest modes are faster than one spring's. Measured
# (tests/dem/test_engine.py::test_where_the_leapfrog_becomes_unstable and the sweep in the
# engine notes): dense frictional packings, 2D and 3D, with and without rolling resistance
# and damping, are stable up to 0.7 and reach the leapfrog's Nyquist limit between 0.75 and
# 0.9 (the kinetic energy ½ m v_{n−½}·v_{n+½} turns negative).
STABLE_FRACTION = 0.7
# Verlet skin / mean radius: quasi-static packings rebuild rarely, so a thin skin (fewer
# pairs per step) is fastest; see benchmarks/dem_throughput.py --skin
DEFAULT_SKIN_FRACTION = 0.04
# below this many particles a step is too short to share between threads
PARALLEL_MIN_PARTICLES = 1000
# auto kernel choice: the compilation not in use is re-timed on RETIME_SAMPLE steps after
# every RETIME_STEPS steps of the other (≤ 1 % of the time when one is twice as fast as
# the other); a switch needs the other to be faster by 1/SWITCH_GAIN; calls shorter than
# MIN_TIMED_STEPS steps are not timed
RETIME_STEPS = 10_000
RETIME_SAMPLE = 200
SWITCH_GAIN = 0.9
MIN_TIMED_STEPS = 50
# reordering along a Morton curve (``reorder``): the auto mode reorders packings of at
# least REORDER_MIN_PARTICLES spheres, whose rows no longer fit a core's caches (below it
# the rows of all particles stay cached whatever their order); the order has decayed when
# the fraction of pairs more than REORDER_WINDOW rows apart (96 kB of particle rows) exceeds
# REORDER_FACTOR × its value at the first build after the last reorder (or after reordering
# was switched on) + REORDER_MARGIN, or REORDER_FAR_MAX whatever the baseline (an order far
# from local from the start, e.g. ``sort=False`` on generated positions: 0.94 for a random
# order of 32,000 spheres, 0.11 along the curve, 0.24 in the construction's bin order)
REORDER_MIN_PARTICLES = 4000
REORDER_WINDOW = 1024
REORDER_FACTOR = 1.5
REORDER_MARGIN = 0.05
REORDER_FAR_MAX = 0.5


def critical_time_step(particles: Particles, law: ContactLaw) -> float:
    """Stability limit of the explicit scheme, s: min over particles of √(m/kn) and
    √(I/(ks r²)) for the stiffest contact, reduced for dashpots by 2(√(1+ζ²) − ζ) when that
    is below one (central-difference limit of a damped oscillator)."""
    kn, ks = law.max_stiffness(float(particles.radius.max()))
    m = particles.mass
    inertia = particles.inertia
    r = particles.radius
    t = min(float(np.min(np.sqrt(m / kn))), float(np.min(np.sqrt(inertia / (ks * r * r)))))
    a = law.to_array()
    zeta = max(a[LAW_ZETA_N], a[LAW_ZETA_T])
    return t * min(1.0, 2.0 * (math.sqrt(1.0 + zeta * zeta) - zeta))


def clump_critical_time_step(clumps: Clumps, law: ContactLaw) -> float:
    """The critical step of rigid clumps, s: min over bodies of √(m_eff/k) for the stiffer of
    kn and ks, with the effective mass of a contact on the body's outermost surface point,
    1/m_eff = 1/M + ρ²/I_min (ρ = the largest member-surface distance from the centre), a
    lower bound of the mass seen by any contact; dashpots reduce it as in
    ``critical_time_step``."""
    rmax = max(float(s.radius.max()) for s in clumps.shapes)
    kn, ks = law.max_stiffness(rmax)
    rho = np.array([clumps.shapes[s].extent for s in clumps.shape])
    inertia = clumps.inertia
    imin = inertia.min(axis=1) if clumps.dim == 3 else inertia[:, 2]
    meff = 1.0 / (1.0 / clumps.mass + rho ** 2 / imin)
    t = float(np.min(np.sqrt(meff / max(kn, ks))))
    a = law.to_array()
    zeta = max(a[LAW_ZETA_N], a[LAW_ZETA_T])
    return t * min(1.0, 2.0 * (math.sqrt(1.0 + zeta * zeta) - zeta))


class Simulation(Measures, Checkpoints):
    """A DEM packing in a deformable periodic cell.

    Parameters
    ----------
    particles : Particles (free spheres; None or empty with ``clumps`` only)
    clumps : ``dem.engine.clumps.Clumps`` rigid multi-sphere bodies (their members follow the
        free spheres in the engine's rows; members of one clump never interact). A clump of
        one member at its centre is a sphere and runs as one: it is appended to the free
        spheres (``clump_spheres`` lists which input clumps; ``sim.clumps`` holds the rest)
    cell : (3, 3) array, columns are the cell vectors, m
    law : ContactLaw
    local_damping : Cundall local (non-viscous) damping coefficient in [0, 1)
    dt : time step, s; default ``safety`` × ``critical_time_step``; above the stability
        limit ``dt_stable`` = 0.7 × the critical step it is refused
    safety : fraction of the critical step used when ``dt`` is not given, in (0, 0.7]
    skin : Verlet skin, m; default 0.04 × mean radius (fastest in benchmarks/dem_throughput.py)
    threads : Numba threads for the force loops (results do not depend on it)
    sort : reorder the particles by cell-list bin for cache locality (default); particle k
        of the simulation is then particle ``order[k]`` of the input
    kernel : "auto" (parallel when it pays: ≥ PARALLEL_MIN_PARTICLES particles, more than
        one thread and a fast threading layer, see ``dem.engine.threads``), "serial" or
        "parallel" (forced; both give bit-identical results)
    reorder : "auto" (on for ≥ REORDER_MIN_PARTICLES spheres without clumps), True or
        False. On, the engine renumbers its rows along a Morton curve of the fractional
        coordinates at a neighbour-list build where the order has decayed since the first
        build (or is far from local in any case; ``REORDER_*``), carrying every
        per-particle array and the contact history. Every accessor (positions, velocities, radius, contacts, checkpoints) keeps
        the simulation's particle order (``order``); the dynamics equal those without
        reordering to round-off (sums run in another order), not bit for bit. Packings with
        clumps are not reordered (True is refused for them).
    """

    def __init__(self, particles: Particles | None, cell, law: ContactLaw | None = None, *,
                 clumps: Clumps | None = None, local_damping: float = 0.0, dt: float | None = None, safety: float = 0.25,
                 skin: float | None = None, threads: int | None = None,
                 servo: ServoSettings | None = None, sort: bool = True, kernel: str = "auto",
                 reorder: bool | str = "auto"):
        law = law or ContactLaw()
        if clumps is not None and not isinstance(clumps, Clumps):
            raise TypeError("clumps must be a dem.engine.clumps.Clumps")
        #: input clumps run as free spheres (one member at the centre: ``split_spherical``);
        #: input clump ``clump_spheres[j]`` is input sphere ``n_particles + j``
        self.clump_spheres = np.zeros(0, np.int64)
        clump_rows = None
        if clumps is not None:
            if particles is not None and not isinstance(particles, Particles):
                raise TypeError("particles must be a dem.Particles")
            if particles is not None and particles.dim != clumps.dim:
                raise ValueError(f"clumps are {clumps.dim}D and particles {particles.dim}D")
            spheres, clumps, self.clump_spheres, clump_rows = split_spherical(clumps)
            if spheres is not None:
                particles = spheres if particles is None else Particles(spheres.dim, *(
                    np.concatenate([getattr(particles, f), getattr(spheres, f)]) for f in
                    ("positions", "radius", "density", "velocities", "angular_velocities")))
        if particles is None:
            if clumps is None:
                raise ValueError("give particles, clumps or both")
            particles = Particles.create(clumps.dim, np.zeros((0, 3)), np.zeros(0))
        if not isinstance(particles, Particles):
            raise TypeError("particles must be a dem.Particles")
        dim = particles.dim
        if clumps is not None and clumps.dim != dim:
            raise ValueError(f"clumps are {clumps.dim}D and particles {dim}D")
        h = _validate_cell(cell, dim)
        if dim == 2 and law.to_array()[0] > 0:
            raise ValueError("HertzNormal is the sphere–sphere law; 2D disks (cylinders in "
                             "line contact) need LinearNormal")
        if not (0 <= local_damping < 1):
            raise ValueError(f"local_damping must be in [0, 1), got {local_damping!r}")
        if not (0 < safety <= STABLE_FRACTION):
            raise ValueError(f"safety must be in (0, {STABLE_FRACTION}], got {safety!r}")
        crit = [critical_time_step(particles, law)] if particles.n else []
        if clumps is not None:
            crit.append(clump_critical_time_step(clumps, law))
        self.dt_critical = min(crit)
        if dt is None:
            dt = safety * self.dt_critical
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be finite and > 0 s, got {dt!r}")
        if dt > self.dt_stable:
            raise ValueError(f"dt = {dt:.4g} s is above the stability limit: dt must be in "
                             f"(0, {self.dt_stable:.4g}] s ({STABLE_FRACTION} × the critical "
                             f"step {self.dt_critical:.4g} s) for this packing and contact law")
        radii = particles.radius if clumps is None else np.concatenate(
            [particles.radius] + [clumps.shapes[k].radius for k in clumps.shape])
        rmean = float(radii.mean())
        skin = DEFAULT_SKIN_FRACTION * rmean if skin is None else float(skin)
        if not (math.isfinite(skin) and skin > 0):
            raise ValueError(f"skin must be finite and > 0 m, got {skin!r}")
        if kernel not in ("auto", "serial", "parallel"):
            raise ValueError(f"kernel must be 'auto', 'serial' or 'parallel', got {kernel!r}")
        self.kernel_choice = kernel
        if reorder not in ("auto", True, False):
            raise ValueError(f"reorder must be 'auto', True or False, got {reorder!r}")
        self.threads = threads
        if threads is not None:
            if not (1 <= threads <= numba.config.NUMBA_NUM_THREADS):
                raise ValueError(f"threads must be in [1, {numba.config.NUMBA_NUM_THREADS}]")
        order = spatial_order(particles.positions, h) if sort else np.arange(particles.n)
        if clumps is not None:
            border = spatial_order(clumps.positions, h) if sort else np.arange(clumps.n)
            clumps = clumps.take(border)
            #: body k of this simulation is clump ``body_order[k]`` of the input
            self.body_order = clump_rows[border]
        if sort:
            particles = Particles(dim, *(np.ascontiguousarray(getattr(particles, f)[order]) for f in
                                         ("positions", "radius", "density", "velocities",
                                          "angular_velocities")))
        #: particle k of this simulation is particle ``order[k]`` of the input
        self.order = order
        self.particles = particles
        self.clumps = clumps
        self.dim = dim
        self.law = law
        self.dt = float(dt)
        self.skin = skin
        self.local_damping = float(local_damping)
        self.servo = servo or ServoSettings()
        n = particles.n
        pdat = np.zeros((n, PCOLS))
        pdat[:, 0:3] = particles.positions
        pdat[:, PR] = particles.radius
        pdat[:, PV:PV + 3] = particles.velocities
        pdat[:, PM] = particles.mass
        pdat[:, PW:PW + 3] = particles.angular_velocities
        pdat[:, PI] = particles.inertia
        inv = np.column_stack([1.0 / particles.mass, 1.0 / particles.inertia])
        bodies = None
        if clumps is not None:
            pdat, inv, bodies = _with_members(pdat, inv, clumps)
        self.state = EngineState.new(pdat, inv, h, _volume(h, dim),
                                     capacity=max(64, 6 * pdat.shape[0]), bodies=bodies)
        self._set_servo_params()
        #: engine row r holds particle ``rows_to_particles[r]`` of the simulation's order
        #: (None until the first reorder: the identity)
        self.rows_to_particles = None
        self.set_reorder(clumps is None and n >= REORDER_MIN_PARTICLES
                         if reorder == "auto" else reorder)
        self.wall_time = 0.0
        self._init_runtime()

    def _init_runtime(self):
        # not state: rebuilt after a checkpoint load
        self._scratch_g = None
        self.kernel_calls = 0
        self._last_kernel = None
        self._cost = {}           # wall s per step of each compilation, as measured
        self._compiled = None     # "serial" | "parallel": the compilation the last run used
        self._numba_threads = None  # Numba's thread count to give back at the end of a run
        self._since_retime = 0    # steps since the compilation not in use was timed
        self._retiming = False

    # ------------------------------------------------------------------ internals
    def _set_servo_params(self):
        sp = self.state.spar
        sp[K.S_GAIN] = self.servo.gain
        sp[K.S_MAXRATE] = self.servo.max_rate
        sp[K.S_SMOOTH] = self.servo.smoothing

    # ------------------------------------------------------------------ control
    def _component(self, name):
        if name not in COMPONENTS or (self.dim == 2 and name not in COMPONENTS_2D):
            allowed = COMPONENTS_2D if self.dim == 2 else tuple(COMPONENTS)
            raise ValueError(f"unknown stress/strain component {name!r}: allowed {allowed}")
        return COMPONENTS[name]

    def control(self, strain_rate=None, stress=None, *, mean_stress=None,
                constant_volume=(), velocity_gradient=None,
                servo: ServoSettings | None = None):
        """Set how each cell component is driven from now on.

        strain_rate : {component: rate} compression-positive strain rates, 1/s (shear:
            engineering γ̇, simple-shear kinematics). Components not named anywhere are held
            at zero strain rate.
        stress : {component: target} stress targets, Pa, compression positive.
        mean_stress : hold p at this value (Pa, > 0) by shifting all stress-controlled
            normal components together (their differences stay as given in ``stress``).
        constant_volume : normal components that take up the volume change so that the
            cell volume is constant to round-off.
        velocity_gradient : instead of ``strain_rate``, the full 3×3 velocity gradient
            L = ∂v/∂x of the cell (1/s, continuum convention: tension positive, rotation
            included) for every component that is not stress-controlled.
        """
        strain_rate = dict(strain_rate or {})
        stress = dict(stress or {})
        a = self.state
        mode = np.zeros((3, 3), np.int64)
        target = np.zeros((3, 3))
        rate = np.zeros((3, 3))
        if velocity_gradient is not None:
            if strain_rate:
                raise ValueError("give either strain_rate or velocity_gradient, not both")
            lg = np.array(velocity_gradient, dtype=float)
            if lg.shape != (3, 3) or not np.all(np.isfinite(lg)):
                raise ValueError("velocity_gradient must be a finite 3x3 array, 1/s")
            if self.dim == 2 and (np.any(lg[2, :] != 0) or np.any(lg[:, 2] != 0)):
                raise ValueError("a 2D velocity_gradient must have zero third row and column")
            rate[:] = lg
        seen = {}
        for kind, d in (("strain_rate", strain_rate), ("stress", stress)):
            for name, value in d.items():
                ia, ib = self._component(name)
                if name in seen:
                    raise ValueError(f"component {name} is given twice ({seen[name]} and {kind})")
                seen[name] = kind
                value = float(value)
                if not math.isfinite(value):
                    raise ValueError(f"{kind}[{name}] must be finite, got {value!r}")
                if kind == "strain_rate":
                    rate[ia, ib] = -value
                else:
                    if ia == ib and value <= 0 and mean_stress is None:
                        raise ValueError(f"stress target {name} must be > 0 Pa (compression "
                                         f"positive), got {value!r}")
                    mode[ia, ib] = mode[ib, ia] = K.MODE_STRESS
                    target[ia, ib] = target[ib, ia] = value
        for name in constant_volume:
            ia, ib = self._component(name)
            if ia != ib:
                raise ValueError(f"constant_volume takes normal components, got {name!r}")
            if name in seen:
                raise ValueError(f"component {name} is already {seen[name]}-controlled")
            mode[ia, ia] = K.MODE_VOLUME
        if constant_volume and all(mode[i, i] == K.MODE_VOLUME for i in range(self.dim)):
            raise ValueError("constant_volume: at least one normal component must be prescribed")
        sp = a.spar
        if mean_stress is not None:
            if not (math.isfinite(mean_stress) and mean_stress > 0):
                raise ValueError(f"mean_stress must be finite and > 0 Pa, got {mean_stress!r}")
            if not any(mode[i, i] == K.MODE_STRESS for i in range(self.dim)):
                raise ValueError("mean_stress needs at least one stress-controlled normal component")
            sp[K.S_CONSTP] = 1.0
            sp[K.S_PTARGET] = mean_stress
        else:
            sp[K.S_CONSTP] = 0.0
            diag = [target[i, i] for i in range(self.dim) if mode[i, i] == K.MODE_STRESS]
            sp[K.S_PTARGET] = float(np.mean(diag)) if diag else 0.0
        if servo is not None:
            self.servo = servo
            self._set_servo_params()
        a.mode[:] = mode
        a.target[:] = target
        a.rate[:] = rate

    # ------------------------------------------------------------------ running
    def run(self, steps: int, *, until=None, progress: bool = False, chunk: int = 2000,
            callback=None) -> str:
        """Advance up to ``steps`` steps. Returns "done", "stopped" (``until`` met).

        until : None; ("strain", component, value) stop when the compression-positive
            normal strain −ln F_aa (F = H H_ref⁻¹, reference set by ``mark_reference``) of a
            normal component, or the engineering shear strain of a shear component,
            reaches ``value``; or ("equilibrium", tol_stress, tol_unbalanced): every
            stress-controlled normal component within tol_stress × p* of its target and
            the unbalanced-force ratio below tol_unbalanced.
        callback : called as callback(sim) after every chunk of steps.
        """
        if int(steps) != steps or steps < 0:
            raise ValueError(f"steps must be a non-negative integer, got {steps!r}")
        steps = int(steps)
        a = self.state
        sp = a.spar
        stop_progress = self._set_until(until)
        lp = tuple(self.law.to_array())
        # a frictionless law's loop keeps no shear force (contact._contact_forces): shear
        # forces stored by a frictional run are first released by one step of the frictional
        # loop, whose cap of zero removes them and books their energy as slip work
        frictional = law_kind(lp)[2]
        release = (not frictional
                   and bool(np.any(a.hs[0:3, :int(a.acc[K.A_NPAIRS])])))
        if self._scratch_g is None:
            # per-thread chunk scratch, indexed by numba.get_thread_id() in the pair loop
            nt = numba.config.NUMBA_NUM_THREADS
            self._scratch_g = np.empty((nt, G_ROWS, K.PAIR_CHUNK))
        bar = None
        if progress:
            try:
                from tqdm.auto import tqdm
            except ImportError:  # progress is a convenience, never a requirement
                tqdm = None
            if tqdm is None:
                pass
            elif stop_progress is not None:
                # a strain stop: the bar counts towards the strain, not the step cap, so it
                # ends at 100 % when the strain is reached (and its time left means something)
                bar = tqdm(total=100.0, unit="%", leave=False,
                           bar_format="{l_bar}{bar}| {n:.1f}/100 % [{elapsed}<{remaining}]")
            else:
                bar = tqdm(total=steps, unit="step", leave=False)
        done = 0
        status = "done"
        t0 = _time.perf_counter()
        # Numba's thread count as the caller had it, where ``_kernel`` changes it (the
        # one-thread steps set it to one): given back afterwards, so that the next call
        # (threads=None reads it) and the caller's own code see theirs
        self._numba_threads = None
        try:
            while done < steps:
                nstep = min(chunk, steps - done)
                before = int(a.acc[K.A_STEP])
                self._retiming = False
                kind, nthreads = self._choose_kernel()
                retiming = self._retiming
                if retiming:
                    nstep = min(nstep, RETIME_SAMPLE)
                    self._since_retime = 0
                if release:
                    nstep = 1
                kernel = self._kernel(kind, nthreads, lp)
                tk = _time.perf_counter()
                cfg = _step.StepConfig.of(self.dim, self.dt, self.skin, self.local_damping,
                                          frictional or release, lp)
                code = kernel(nstep, cfg, self._scratch_g, a.as_kernel_tuple())
                tk = _time.perf_counter() - tk
                self.kernel_calls += 1
                ran = int(a.acc[K.A_STEP]) - before
                release = release and ran == 0
                if ran >= MIN_TIMED_STEPS:
                    old = self._cost.get(kind)
                    c = tk / ran
                    self._cost[kind] = c if old is None else 0.5 * (old + c)
                if not retiming:
                    self._since_retime += ran
                done += ran
                if bar is not None:
                    if stop_progress is not None:
                        bar.update(max(0.0, 100.0 * stop_progress() - bar.n))
                    else:
                        bar.update(ran)
                if code == StepStatus.PAIR_CAPACITY:
                    a.grow(int(a.acc[K.A_REBUILD]))
                    continue
                if code == StepStatus.REORDER:
                    self._reorder()
                    continue
                if code == StepStatus.NON_FINITE:
                    raise FloatingPointError(
                        f"non-finite state at step {int(a.acc[K.A_STEP])}: the time step "
                        f"{self.dt:.3g} s is too large for the loading, or the input is bad")
                if callback is not None:
                    callback(self)
                if code == StepStatus.STOPPED:
                    status = "stopped"
                    if bar is not None:
                        bar.update(bar.total - bar.n)     # the condition is met: 100 %
                    break
        finally:
            if self._numba_threads is not None:
                numba.set_num_threads(self._numba_threads)
                self._numba_threads = None
            if bar is not None:
                bar.close()
            self.wall_time += _time.perf_counter() - t0
            sp[K.S_STOPMODE] = K.STOP_NONE
        return status

    def _choose_kernel(self) -> tuple[str, int]:
        """("parallel" | "serial", threads) for the next kernel call.

        Auto mode: parallel only with ≥ PARALLEL_MIN_PARTICLES particles, more than one
        thread and a threading layer whose launches are cheap (``dem.engine.threads``);
        then the wall time per step of both compilations is measured as the run goes (the
        one not in use is re-timed on ``RETIME_SAMPLE`` steps every ``RETIME_STEPS``) and
        the faster one runs.
        Both give bit-identical results, so switching is free; it is what keeps a parallel
        run from crawling when other processes take the cores (seen: 40× slower than serial
        with omp on a busy 2-core machine)."""
        nthreads = self._caller_threads()
        if self.kernel_choice != "auto":
            return self.kernel_choice, (nthreads if self.kernel_choice == "parallel" else 1)
        if not self._shares_threads(nthreads):
            return "serial", 1
        cs, cp = self._cost.get("serial"), self._cost.get("parallel")
        if cp is None:
            return "parallel", nthreads
        if cs is None:
            return "serial", 1
        cur = self._last_kernel[0] if self._last_kernel else "parallel"
        other = "serial" if cur == "parallel" else "parallel"
        # hysteresis: switch only for a clear gain, so timing noise does not flap the choice
        best = other if self._cost[other] < SWITCH_GAIN * self._cost[cur] else cur
        if self._since_retime >= RETIME_STEPS:
            best = "serial" if best == "parallel" else "parallel"   # a short re-timing call
            self._retiming = True
        return best, (nthreads if best == "parallel" else 1)

    def _caller_threads(self) -> int:
        """The threads the caller gave this run: ``threads``, else Numba's count as it was
        when ``run`` began. Not Numba's count now: ``_kernel`` sets it to one for the
        one-thread steps, and reading that back would keep the rest of the call on one
        thread (and on a second compilation) after the first re-timing."""
        if self.threads:
            return self.threads
        return (self._numba_threads if self._numba_threads is not None
                else numba.get_num_threads())

    def _shares_threads(self, nthreads: int) -> bool:
        """Auto mode may share the steps between threads: ≥ PARALLEL_MIN_PARTICLES
        particles, more than one thread, a threading layer whose launches are cheap."""
        return (nthreads >= 2 and self.n >= PARALLEL_MIN_PARTICLES
                and _threads.health()["fast"])

    def _kernel(self, kind: str, nthreads: int, lp):
        # auto mode with threads to share runs its one-thread ("serial") steps on the
        # parallel compilation set to one thread: the same results, as fast per step as the
        # serial compilation (docs/performance.md, "DEM cold start"), and the user waits for
        # one compilation instead of two
        compiled_parallel = kind == "parallel" or (
            self.kernel_choice == "auto"
            and self._shares_threads(self._caller_threads()))
        if compiled_parallel and numba.get_num_threads() != nthreads:
            if self._numba_threads is None:
                self._numba_threads = numba.get_num_threads()
            numba.set_num_threads(nthreads)
        self._last_kernel = (kind, nthreads)
        self._compiled = "parallel" if compiled_parallel else "serial"
        return _step.kernel(compiled_parallel, lp, bodies=self.state.bdat.shape[0] > 0)

    def _reorder(self) -> None:
        """Renumber the engine's rows along a Morton curve (``pairs.morton_order``),
        carrying the per-particle arrays and the pair list with its history, re-indexed
        (a pair whose rows swap is stored the other way round: image 26 − k, its history
        and forces, which belong to j, negated, its torques exchanged) and re-sorted by i;
        the rebuild the kernel was about to run then carries the history over."""
        a = self.state
        if a.bdat.shape[0]:
            raise RuntimeError("packings with clumps are not reordered")
        n = a.pdat.shape[0]
        new = morton_order(a.pdat[:, 0:3], a.h, self.dim)   # new row r is old row new[r]
        rank = np.empty(n, np.int64)
        rank[new] = np.arange(n)
        for name in ("pdat", "inv", "frc", "disp"):
            setattr(a, name, np.ascontiguousarray(getattr(a, name)[new]))
        k = a.npairs
        i = rank[a.pij[:k, 0]]
        j = rank[a.pij[:k, 1]]
        img = a.pij[:k, 2].astype(np.int64)
        sw = i > j
        i, j = np.where(sw, j, i), np.where(sw, i, j)
        img = np.where(sw, 26 - img, img)
        hs = a.hs[:, :k].copy()
        hs[:, sw] = -hs[:, sw]
        o = a.o[:, :k].copy()
        o[0:3, sw] = -o[0:3, sw]
        o[3:6, sw], o[6:9, sw] = o[6:9, sw].copy(), o[3:6, sw].copy()
        by_i = np.argsort(i, kind="stable")
        a.pij[:k, 0] = i[by_i]
        a.pij[:k, 1] = j[by_i]
        a.pij[:k, 2] = img[by_i]
        a.hs[:, :k] = hs[:, by_i]
        a.o[:, :k] = o[:, by_i]
        a.pair_off[0] = 0
        np.cumsum(np.bincount(i, minlength=n), out=a.pair_off[1:])
        pub = np.arange(n) if self.rows_to_particles is None else self.rows_to_particles
        self.rows_to_particles = pub[new]
        a.acc[K.A_NREORDER] += 1.0
        a.acc[K.A_ORDER_BASE] = -1.0
        a.acc[K.A_REBUILD] = 1.0

    def set_reorder(self, on: bool) -> None:
        """Reorder the engine's rows from now on (``Simulation(reorder=...)``), or stop; the
        setting is kept in checkpoints. Refused (ValueError) for packings with clumps."""
        if on not in (True, False):
            raise ValueError(f"reorder must be True or False, got {on!r}")
        if on and self.state.bdat.shape[0]:
            raise ValueError("reorder=True needs a packing without clumps (their member rows "
                             "are not reordered); use 'auto' or False")
        sp = self.state.spar
        sp[K.S_REORDER_FACTOR] = REORDER_FACTOR if on else 0.0
        sp[K.S_REORDER_MARGIN] = REORDER_MARGIN
        sp[K.S_REORDER_WINDOW] = REORDER_WINDOW
        sp[K.S_REORDER_FAR_MAX] = REORDER_FAR_MAX
        self.state.acc[K.A_ORDER_BASE] = -1.0     # the baseline: the next build's order

    @property
    def reorders(self) -> int:
        """How often the engine's rows have been renumbered (``reorder``)."""
        return int(self.state.acc[K.A_NREORDER])

    def threading(self) -> dict:
        """How the last ``run`` stepped: kernel ("parallel"/"serial"), threads, the
        compilation that ran them (``compilation``: one thread may run the parallel one), Numba's
        threading layer (None if no parallel region has run in this process) and, once
        probed, the cost of one parallel launch (s) — see ``dem.engine.threads``."""
        kind, nt = self._last_kernel or ("not run", 0)
        h = _threads._health or {}
        return {"kernel": kind, "threads": nt, "compilation": self._compiled,
                "layer": _threads.current_layer(),
                "launch_cost_s": h.get("launch_cost_s"), "layer_fast": h.get("fast"),
                "wall_s_per_step": {k: float(v) for k, v in self._cost.items()},
                "numba": numba.__version__}

    def _set_until(self, until):
        """Set the kernel's stop condition; returns, for a strain stop, a function giving the
        fraction of the way from the present strain to the target (for progress), else None."""
        sp = self.state.spar
        sp[K.S_STOPMODE] = K.STOP_NONE
        if until is None:
            return None
        kind = until[0]
        if kind == "strain":
            _, name, value = until
            ia, ib = self._component(name)
            value = float(value)

            def measure():
                # the kernel's stop quantity: −ln F_aa, or F_ab + F_ba (= −γ_ab, engineering
                # shear strain compression positive)
                f = self.state.h @ np.linalg.inv(self.state.hstart)
                return -math.log(f[ia, ia]) if ia == ib else float(f[ia, ib] + f[ib, ia])
            cur = measure()
            if ia == ib:
                sp[K.S_STOPMODE] = K.STOP_NORMAL_STRAIN
            else:
                sp[K.S_STOPMODE] = K.STOP_SHEAR_STRAIN
                value = -value
            sp[K.S_STOPA] = ia
            sp[K.S_STOPB] = ib
            sp[K.S_STOPVAL] = value
            sp[K.S_STOPDIR] = 1.0 if value >= cur else -1.0
            span = value - cur
            if span == 0.0:
                return None

            return lambda: min(max((measure() - cur) / span, 0.0), 1.0)
        elif kind == "equilibrium":
            _, tol_p, tol_u = until
            if not (tol_p > 0 and tol_u > 0):
                raise ValueError("equilibrium tolerances must be > 0")
            if sp[K.S_PTARGET] <= 0:
                raise ValueError("equilibrium needs stress-controlled components")
            sp[K.S_STOPMODE] = K.STOP_EQUILIBRIUM
            sp[K.S_TOLP] = tol_p
            sp[K.S_TOLUNB] = tol_u
        else:
            raise ValueError(f"until must be ('strain', comp, value) or "
                             f"('equilibrium', tol_stress, tol_unbalanced), got {until!r}")

    def control_isotropic(self, p0: float, *, shear_free: bool = True,
                          servo: ServoSettings | None = None) -> None:
        """Stress control towards the isotropic state: every normal stress at p0 (Pa,
        compression positive) and, with ``shear_free``, every shear stress at zero — the
        cell then shears as well as stretches, so that no deviatoric stress is locked into
        the packing (with the normal components alone, 2000 spheres kept q/p of 0.014–0.042
        after compaction, 500 spheres 0.087; held at zero: 0.003–0.006)."""
        if self.dim == 2:
            normal, shear = COMPONENTS_2D[:2], COMPONENTS_2D[2:]
        else:
            normal, shear = ("11", "22", "33"), ("12", "13", "23")
        stress = {c: p0 for c in normal}
        if shear_free:
            stress.update({c: 0.0 for c in shear})
        self.control(stress=stress, servo=servo)

    def compact(self, p0: float, *, tol_stress: float = 0.005, tol_unbalanced: float = 0.01,
                max_steps: int = 2_000_000, progress: bool = False,
                servo: ServoSettings | None = None, shear_free: bool = True) -> str:
        """Isotropic compaction (or swelling) to mean stress p0 (Pa) under stress control
        (``control_isotropic``), with ``servo`` (default the current one), until every
        controlled stress is within ``tol_stress`` · p0 of its target and the unbalanced
        force ratio is below ``tol_unbalanced``. ``dem.lab.samples.compact`` adds a fast
        approach from the gas."""
        self.control_isotropic(p0, shear_free=shear_free, servo=servo)
        return self.run(max_steps, until=("equilibrium", tol_stress, tol_unbalanced),
                        progress=progress)

    def mark_reference(self):
        """Measure strains from the current cell from now on (start of a test)."""
        self.state.hstart[:] = self.state.h

    def set_friction(self, mu: float):
        self.law = self.law.with_friction(mu)

    @property
    def dt_stable(self) -> float:
        """Largest accepted time step, s: ``STABLE_FRACTION`` × ``dt_critical``."""
        return STABLE_FRACTION * self.dt_critical


def _with_members(pdat, inv, clumps: Clumps):
    """Append the clumps' member spheres to the free spheres' rows: a member carries its
    body's mass (the dashpot's m*) and spin; its fluctuating velocity is V + ω × a."""
    nfree = pdat.shape[0]
    bdat, mdat, boff, body, rad, x = body_arrays(clumps, nfree)
    nm = len(rad)
    mem = np.zeros((nm, PCOLS))
    mem[:, 0:3] = x
    mem[:, PR] = rad
    arm = x - clumps.positions[body]
    mem[:, PV:PV + 3] = clumps.velocities[body] + np.cross(clumps.angular_velocities[body], arm)
    mem[:, PM] = clumps.mass[body]
    mem[:, PW:PW + 3] = clumps.angular_velocities[body]
    imin = clumps.inertia.min(axis=1)
    mem[:, PI] = imin[body]
    minv = np.column_stack([1.0 / mem[:, PM], 1.0 / mem[:, PI]])
    grp = np.concatenate([np.arange(nfree), nfree + boff[body]]).astype(np.int64)
    return (np.vstack([pdat, mem]), np.vstack([inv, minv]), (bdat, mdat, boff, grp))
