"""grainlaw.constitutive — critical-state elastoplasticity for FE codes."""
