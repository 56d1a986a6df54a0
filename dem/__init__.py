"""grainlaw.dem — a compact Numba discrete element method on a deformable periodic cell.

Spheres (3D) and disks (2D, unit thickness), a contact law composed of normal, tangential
and rolling parts, a stress/strain-controlled cell servo, an energy audit, checkpoints.
"""
from .bodies import Particles
from .cell import box
from .contact import (ContactLaw, LinearNormal, HertzNormal, CoulombTangential,
                      MindlinTangential, RollingResistance)
from .engine import Simulation, ServoSettings, critical_time_step
from .network import ContactNetwork
from .prepare import Sample
from .run import run  # dem.run(sample, path, ...); the module stays importable as dem.run

__all__ = ["Particles", "box", "ContactLaw", "LinearNormal", "HertzNormal",
           "CoulombTangential", "MindlinTangential", "RollingResistance", "Simulation",
           "ServoSettings", "critical_time_step", "ContactNetwork", "Sample", "run"]
