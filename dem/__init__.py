"""grainlaw.dem — a compact Numba discrete element method on a periodic cell."""
