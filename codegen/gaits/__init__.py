"""Offline gait design (DESIGN section 6): Hermite-Simpson collocation over the hybrid cycle, the
cold-start guess, the stored gait files.  The command is `python -m codegen.gaits` (`__main__.py`)."""
