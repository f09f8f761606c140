"""Interaction ProMPs: the model (`model`), its basis, conditioning internals and the phase search (`phase`)."""

from estimators.promp.basis import GaussianBasis, check_observation, spread_indices
from estimators.promp.model import ProMP

__all__ = ["GaussianBasis", "ProMP", "check_observation", "spread_indices"]
