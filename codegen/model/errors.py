"""Errors raised while reading a robot description or a robot spec."""
from __future__ import annotations


class ModelError(ValueError):
    """A URDF or robot spec that guidedog cannot turn into a model.

    The message always names the file and, where there is one, the link or joint at fault.
    """

    def __init__(self, path: object, what: str) -> None:
        self.path = str(path)
        self.what = what
        super().__init__(f"{self.path}: {what}")
