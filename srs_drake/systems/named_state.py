"""The systems' state convention, as a mixin: state is named discrete groups (one
BasicVector each, declared into `self._groups`), read and written by name, so a Context
says everything a system will do and nothing is deep-copied at a tick (no dict in
abstract state)."""

from __future__ import annotations

import numpy as np


class NamedGroups:
    """Reads and writes a LeafSystem's named discrete groups (self._groups: name ->
    DiscreteStateIndex)."""

    def _read(self, context, name) -> np.ndarray:
        return context.get_discrete_state(self._groups[name]).value()

    def _write(self, state, name, value) -> None:
        state.get_mutable_discrete_state(self._groups[name]).SetFromVector(value)

    def _mutable(self, state, name) -> np.ndarray:
        return state.get_mutable_discrete_state(self._groups[name]).get_mutable_value()
