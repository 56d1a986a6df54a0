"""Checkpoints of a ``Simulation``: the whole state to one ``.npz`` and back.

``Checkpoints`` is a part of ``Simulation`` (a mixin). ``save_checkpoint`` writes bodies,
pairs with their tangential history, cell, servo state, energy accumulators, time and the
row permutation atomically; ``Simulation.load_checkpoint`` rebuilds a simulation that
continues bit-identically (tested in ``tests/dem``).
"""
from __future__ import annotations

from dataclasses import asdict
import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from . import layout as K
from .bodies import Particles
from .clumps import Clumps
from .contact import ContactLaw
from .servo import ServoSettings
from .state import EngineState

if TYPE_CHECKING:
    from .simulation import Simulation


class Checkpoints:
    """Save and load of a ``Simulation`` (see the module docstring)."""

    def save_checkpoint(self, path) -> Path:
        """Whole state (bodies, pairs with their tangential history, cell, servo, energy
        accumulators, time) to one .npz; ``load_checkpoint`` continues bit-identically."""
        path = Path(path)
        meta = {"dim": self.dim, "dt": self.dt, "dt_critical": self.dt_critical, "skin": self.skin,
                "local_damping": self.local_damping, "threads": self.threads,
                "kernel": self.kernel_choice, "threading": self.threading(),
                "servo": asdict(self.servo), "law": self.law.to_dict(),
                "wall_time": self.wall_time}
        p = self.particles
        tmp = path.with_name(path.name + ".tmp.npz")
        extra = {}
        if self.clumps is not None:
            extra = dict(self.clumps.to_arrays(), c_order=self.body_order)
        if len(self.clump_spheres):
            extra["c_spheres"] = self.clump_spheres
        np.savez(tmp, meta=json.dumps(meta), p_positions=p.positions, p_radius=p.radius,
                 p_density=p.density, p_vel=p.velocities, p_ang=p.angular_velocities,
                 p_order=self.order, **extra, **self.state.as_dict(),
                 **({} if self.rows_to_particles is None
                    else {"p_rows": self.rows_to_particles}))
        tmp.replace(path)  # atomic: a crash never leaves a half-written checkpoint
        return path

    @classmethod
    def load_checkpoint(cls, path, law: ContactLaw | None = None) -> "Simulation":
        """Restore a checkpoint. ``law`` must be the ContactLaw it was saved with (its
        packed form is checked); by default a law is rebuilt from the packed parameters."""
        with np.load(path, allow_pickle=False) as d:
            meta = json.loads(str(d["meta"]))
            parts = Particles(meta["dim"], d["p_positions"], d["p_radius"], d["p_density"],
                              d["p_vel"], d["p_ang"])
            arrays = {k: d[k].copy() for k in d.files
                      if k != "meta" and not k.startswith(("p_", "c_"))}
            order = d["p_order"].copy() if "p_order" in d.files else np.arange(len(d["p_radius"]))
            rows = d["p_rows"].copy() if "p_rows" in d.files else None
            clumps = Clumps.from_arrays(d) if "c_shape" in d.files else None
            body_order = d["c_order"].copy() if clumps is not None else None
            clump_spheres = (d["c_spheres"].copy() if "c_spheres" in d.files
                             else np.zeros(0, np.int64))
        if law is None:
            law = ContactLaw.from_dict(meta["law"])
        elif law.to_dict() != meta["law"]:
            raise ValueError("law differs from the one stored in the checkpoint")
        sim = cls.__new__(cls)
        sim.order = order
        sim.rows_to_particles = rows
        sim.particles = parts
        sim.clumps = clumps
        if clumps is not None:
            sim.body_order = body_order
        sim.clump_spheres = clump_spheres
        sim.dim = meta["dim"]
        sim.law = law
        sim.dt = meta["dt"]
        sim.dt_critical = meta["dt_critical"]
        sim.skin = meta["skin"]
        sim.local_damping = meta["local_damping"]
        sim.threads = meta["threads"]
        sim.kernel_choice = meta.get("kernel", "auto")
        sim.servo = ServoSettings(**meta["servo"])
        sim.wall_time = meta["wall_time"]
        sim.state = EngineState.from_dict(arrays)
        # the rebuild criterion's two largest displacements, from the displacements themselves
        # (a checkpoint may store only the largest)
        d2 = np.sort(np.concatenate(([0.0, 0.0], np.einsum("ij,ij->i", sim.state.disp,
                                                            sim.state.disp))))
        sim.state.acc[K.A_MAXD2], sim.state.acc[K.A_MAXD2_2] = d2[-1], d2[-2]
        sim._init_runtime()
        return sim
