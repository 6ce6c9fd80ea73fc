"""navsim."""
