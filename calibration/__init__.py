"""grainlaw.calibration — fits constitutive models to DEM and published data."""
