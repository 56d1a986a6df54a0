"""grainlaw.dem.engine — the Numba DEM: bodies, periodic cell, contact-law parts and their
kernels, the pair build, the servo, the step loop and ``Simulation``. It knows no loading
paths, samples or fabric (those are ``dem.lab`` and ``dem.micro``).

Importing it puts the omp threading layer before tbb in Numba's priority unless the user
chose a layer (see ``dem.engine.threads`` for why), and first of all drops cached kernels
compiled from other versions of these sources (``dem.engine.cache``).
"""
from .cache import guard_engine as _guard_engine

_guard_engine()

from .bodies import Particles
from .cell import box
from .contact import (ContactLaw, LinearNormal, HertzNormal, CoulombTangential,
                      MindlinTangential, RollingResistance)
from .layout import StepStatus
from .simulation import Simulation, ServoSettings, critical_time_step, PARALLEL_MIN_PARTICLES
from .state import EngineState
from . import threads as _threads

_threads.prefer_fast_layers()

__all__ = ["Particles", "box", "ContactLaw", "LinearNormal", "HertzNormal",
           "CoulombTangential", "MindlinTangential", "RollingResistance", "Simulation",
           "ServoSettings", "critical_time_step", "StepStatus", "EngineState",
           "PARALLEL_MIN_PARTICLES"]
