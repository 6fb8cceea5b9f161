"""The paper's family: sizes x lengths x rotations of a conical spiral (implemented in
dictionary._spirals)."""

from dictionary._spirals import SpiralFamily
from dictionary.families import register_family

Spirals = register_family(SpiralFamily)
