"""Domain randomization: every batch is B uniform draws from Theta (Tobin et al., 2017)."""

from __future__ import annotations

import numpy as np

from pathcl.curricula.base import NOT_IN_BUFFER, Batch, Curriculum, sample_uniforms
from pathcl.dag import LevelFamily


class DomainRandomization(Curriculum):
    """``family.sample_uniform`` for every worker; feedback is ignored. No hyperparameters.

    ``stats()`` has the base keys only (``curriculum``, ``num_updates``, the latest batch's ``level_*_mean``): DR
    has no phases, no paths and no buffer, so it reports no ``phase``, ``terminated_paths`` or ``buffer_fill``
    (readers use ``stats().get(...)``, which gives None)."""

    name = "dr"
    display_name = "DR"

    def __init__(self, family: LevelFamily, batch_size: int, seed: int):
        super().__init__(family, batch_size, seed)

    def _sample(self) -> Batch:
        levels = sample_uniforms(self.family, self.rng, self.batch_size)
        return Batch(levels, np.full(self.batch_size, NOT_IN_BUFFER), train=True, kind="new")

    def _update(self, batch, returns, scores, episodes) -> None:
        return None

    def _update_slots(self, batch, idx, returns, scores, episodes) -> None:
        return None
