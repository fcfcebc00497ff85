"""Pure cores of the ground segment's consumers (no I/O)."""
