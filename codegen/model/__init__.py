"""URDF -> symbolic model: XML checks, kinematic tree, inertia checks, spatial algebra, RNEA / CRBA /
LTDL, contact dynamics and impacts, robot specs (no controller, no C)."""
