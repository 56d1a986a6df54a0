"""The recipes of prepare and run: each field checked when made, the flat keywords the same
recipe, unknown keywords refused."""
import dataclasses
import re

import numpy as np
import pytest

from grainlaw.constitutive import paths as P
from grainlaw.dem.engine import ServoSettings
from grainlaw.dem.engine.simulation import STABLE_FRACTION
from grainlaw.dem.lab import recipes as R
from grainlaw.dem.lab.recipes import (Material, Generation, Compaction, Stepping, Recording,
                                      Driving, merge)
from grainlaw.dem.lab.samples import prepare
from grainlaw.dem.lab.runner import run


@pytest.mark.parametrize("cls, kw, words", [
    (Material, dict(density=0.0), ("density", r"\(0, inf\]")),
    (Material, dict(kn=-1.0), ("kn", "N/m")),
    (Material, dict(ks=float("nan")), ("ks",)),
    (Material, dict(mu=-0.1), ("mu", r"\[0, inf\]")),
    (Material, dict(normal_damping=1.5), ("normal_damping", r"\[0, 1\]")),
    (Material, dict(local_damping=1.0), ("local_damping", r"\[0, 1\)")),
    (Generation, dict(radius_range=(2e-3, 1e-3)), ("radius_range", "r_min <= r_max")),
    (Generation, dict(radius_range=(1e-3, 2e-3), radii=(1e-3, 1e-3)), ("only one of",)),
    (Generation, dict(radii=(1e-3, -1e-3)), ("radii", "> 0")),
    (Generation, dict(mixture={"radii": (1e-3,)}), ("mixture", "fractions")),
    (Generation, dict(method="pluviation"), ("method", "'rsa' or 'expansion'")),
    (Generation, dict(packing_fraction=1.0), ("packing_fraction", r"\(0, 1\)")),
    (Compaction, dict(mu_prep=-1.0), ("mu_prep",)),
    (Compaction, dict(prep_safety=0.9), ("prep_safety", "0.7")),
    (Compaction, dict(prep_safety="fast"), ("prep_safety", "'auto'")),
    (Compaction, dict(tol_stress=0.0), ("tol_stress", r"\(0, 1\)")),
    (Compaction, dict(tol_unbalanced=1.0), ("tol_unbalanced",)),
    (Compaction, dict(max_steps=0), ("max_steps", ">= 1")),
    (Compaction, dict(max_steps=10.5), ("max_steps",)),
    (Compaction, dict(servo={"gain": 0.1}), ("servo", "ServoSettings")),
    (Compaction, dict(inertia_prep=0.2), ("inertia_prep", r"\(0, 0.1\]")),
    (Compaction, dict(approach_inertia=-1e-2), ("approach_inertia",)),
    (Compaction, dict(approach_fraction=1.2), ("approach_fraction",)),
    (Compaction, dict(shear_free="yes"), ("shear_free",)),
    (Stepping, dict(dt=0.0), ("dt", "s")),
    (Stepping, dict(safety=0.8), ("safety", "0.7")),
    (Recording, dict(record_every=0), ("record_every", ">= 1")),
    (Recording, dict(record_every=-0.01), ("record_every",)),
    (Recording, dict(snapshots=("a",)), ("snapshots",)),
    (Driving, dict(inertia=0.0), ("inertia",)),
    (Driving, dict(rate="fast"), ("rate", "'inertia' or 'path'")),
    (Driving, dict(max_rate=float("inf")), ("max_rate",)),
    (Driving, dict(integral=-0.1), ("integral",)),
    (Driving, dict(equilibrium_tol=(0.005,)), ("equilibrium_tol",)),
    (Driving, dict(max_steps=0), ("max_steps",)),
])
def test_a_bad_field_is_a_value_error_naming_it_and_its_range(cls, kw, words):
    with pytest.raises(ValueError) as exc:
        cls(**kw)
    for w in words:
        assert re.search(w, str(exc.value)), (w, str(exc.value))


def test_recipes_are_frozen_and_their_defaults_are_the_old_keywords():
    with pytest.raises(dataclasses.FrozenInstanceError):
        Material().mu = 0.3
    assert Compaction().prep_safety == "auto" and Compaction().max_steps == 2_000_000
    assert Driving().inertia == 1e-3 and Driving().integral == 0.3
    assert Recording().snapshots == ()
    assert R.STABLE_FRACTION == STABLE_FRACTION
    assert Generation(radius_range=[1e-3, 2]).radius_range == (1e-3, 2.0)


def test_flat_keywords_map_onto_fields_and_override_a_recipe_given():
    got = merge("prepare", R.PREPARE_RECIPES, {"compaction": Compaction(mu_prep=0.3)},
                {"mu_prep": 0.1, "kn": 2e5, "dt": 1e-6})
    assert got["compaction"] == Compaction(mu_prep=0.1)
    assert got["material"] == Material(kn=2e5)
    assert got["stepping"] == Stepping(dt=1e-6)
    assert got["generation"] == Generation()
    # each keyword of the flat signatures before the recipes is the field of one recipe
    names = [f.name for c in R.PREPARE_RECIPES.values() for f in dataclasses.fields(c)]
    assert sorted(names) == sorted(_OLD_PREPARE)
    names = [f.name for c in R.RUN_RECIPES.values() for f in dataclasses.fields(c)]
    assert sorted(names) == sorted(_OLD_RUN)


#: prepare's and run's keywords before the recipes, less those still in their signatures
_OLD_PREPARE = ("radius_range radii mixture density kn ks mu mu_prep normal_damping "
                "local_damping dt safety prep_safety method packing_fraction tol_stress "
                "tol_unbalanced max_steps servo inertia_prep approach_inertia "
                "approach_fraction shear_free").split()
_OLD_RUN = ("record_every snapshots snapshot_quantity inertia rate max_rate servo integral "
            "equilibrium_tol max_steps").split()


def test_an_unknown_keyword_is_a_type_error_naming_it():
    with pytest.raises(TypeError, match="'mu_perp'"):
        prepare(20, mu_perp=0.3)
    with pytest.raises(TypeError, match="material must be a Material"):
        prepare(20, material=Compaction())
    with pytest.raises(TypeError, match="'record_evry'"):
        run(None, P.triaxial_compression(100e3, 0.01), record_evry=10)
    with pytest.raises(TypeError, match="driving must be a Driving"):
        run(None, P.triaxial_compression(100e3, 0.01), driving=Recording())


def test_a_bad_flat_keyword_is_refused_before_any_particle_is_made():
    with pytest.raises(ValueError, match="tol_stress"):
        prepare(20, tol_stress=2.0)


def _same_sample(a, b):
    for name, x in a.sim.state.as_dict().items():
        assert np.array_equal(x, getattr(b.sim.state, name)), name
    assert a.meta.keys() == b.meta.keys()
    for k in a.meta:
        if k != "threading":
            assert a.meta[k] == b.meta[k], k


@pytest.mark.slow
def test_flat_keywords_and_recipes_give_the_same_sample_bit_for_bit():
    flat = prepare(40, dim=3, p0=80e3, seed=3, density=2500.0, kn=1.2e5, ks=0.8e5, mu=0.4,
                   local_damping=0.25, radius_range=(0.8e-3, 1.2e-3), mu_prep=0.1,
                   tol_stress=0.01, tol_unbalanced=0.02, inertia_prep=2e-3,
                   approach_fraction=0.45, safety=0.3, prep_safety=0.4)
    rec = prepare(40, dim=3, p0=80e3, seed=3,
                  material=Material(density=2500.0, kn=1.2e5, ks=0.8e5, mu=0.4,
                                    local_damping=0.25),
                  generation=Generation(radius_range=(0.8e-3, 1.2e-3)),
                  compaction=Compaction(mu_prep=0.1, tol_stress=0.01, tol_unbalanced=0.02,
                                        inertia_prep=2e-3, approach_fraction=0.45,
                                        prep_safety=0.4),
                  stepping=Stepping(safety=0.3))
    _same_sample(flat, rec)
    assert flat.meta["mu_prep"] == 0.1 and flat.meta["kn"] == 1.2e5
    # a recipe with a flat override is the recipe with that field replaced
    mixed = prepare(40, dim=3, p0=80e3, seed=3,
                    material=Material(density=2500.0, kn=1.2e5, ks=0.8e5, mu=0.4),
                    generation=Generation(radius_range=(0.8e-3, 1.2e-3)),
                    compaction=Compaction(mu_prep=0.7, tol_stress=0.01, tol_unbalanced=0.02,
                                          inertia_prep=2e-3, approach_fraction=0.45,
                                          prep_safety=0.4),
                    safety=0.3, mu_prep=0.1, local_damping=0.25)
    _same_sample(flat, mixed)


@pytest.mark.slow
def test_run_flat_keywords_and_recipes_give_the_same_result(sample3d):
    path = P.triaxial_compression(100e3, 0.004)
    servo = ServoSettings(gain=0.7, max_rate=20.0)
    a = run(sample3d, path, record_every=40, snapshots=(0.002,), inertia=2e-3, servo=servo,
            integral=0.2, max_steps=100_000)
    b = run(sample3d, path, recording=Recording(record_every=40, snapshots=(0.002,)),
            driving=Driving(inertia=2e-3, servo=servo, integral=0.2, max_steps=100_000))
    assert a.meta["run"] == b.meta["run"]
    for k in a.series:
        assert np.array_equal(a.series[k], b.series[k], equal_nan=True), k
