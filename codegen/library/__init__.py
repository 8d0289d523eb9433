"""What `make codegen` builds: the set of generated functions of a model, C emission, gcc, the
manifest and the importable wrapper (copied to generated/__init__.py)."""
