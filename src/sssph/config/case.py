"""Transition module: what ``sssph.driver`` imports from here, until it imports
:mod:`sssph.config`; then this file goes. The case schema is :mod:`sssph.config.schema`,
its validation :mod:`sssph.config.validate`, the loading :mod:`sssph.config.load`."""

from sssph.config.load import load_case
from sssph.config.schema import SIDES, Case, ChaosSpec

__all__ = ["SIDES", "Case", "ChaosSpec", "load_case"]
