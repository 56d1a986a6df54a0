"""grainlaw.calibration — fits constitutive models to DEM and published data.

Modules (docs/calibration.md): ``experiment`` (the Experiment vocabulary and the
``simulate(params, experiment)`` seam), ``relations`` (closed forms), ``datasets``
(data to fit: ``datasets.published`` loads the published numbers with their units and
provenance; ``python -m grainlaw.calibration.datasets.published --json``), ``fits``
(lmfit fits), ``lab`` (the engineer's calibration tool, docs/lab_tests.md: a test
programme -- TOML naming one CSV per test -- in; a fit of any registered model, ``lab.MODELS``:
``mcc``, ``occ``, ``s``, ``sand`` (Dafalias & Manzari), ``norsand`` (Nor-Sand), ``casm``
(S/CASM), with 95 % intervals; predictions; material cards; under ``grainlaw fit |
predict | export``), ``heldout`` (calibrate on some DEM paths, predict others),
``claims`` (seed 000's yield surfaces beside Cam-clay), ``dem_inverse`` (the DEM's own
micro-parameters), ``demo`` (``grainlaw demo``), ``quick_demo`` (``grainlaw demo
--quick``). The console script is ``grainlaw.cli``.

Imports ``dem`` (through ``dem.lab`` and ``dem.micro``) and ``constitutive``; neither of
them imports this package.
"""
