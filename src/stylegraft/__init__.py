"""stylegraft: graft the style of one character's motion onto a character with a different body.

An implementation of Abdul-Massih, Yoo and Benes, *Motion Style Retargeting to Characters With
Different Morphologies*. Quaternions are w, x, y, z everywhere.
"""

from .errors import FormatError, ProjectError, SkeletonError, SolveError, StylegraftError
from .motion import Motion, concatenate
from .skeleton import Skeleton

__version__ = "0.1.0"

__all__ = [
    "FormatError",
    "Motion",
    "ProjectError",
    "Skeleton",
    "SkeletonError",
    "SolveError",
    "StylegraftError",
    "concatenate",
]
