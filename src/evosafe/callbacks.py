"""What the epoch loop calls besides the algorithm: callbacks.

A callback sees the rollout step by step (:meth:`Callback.on_step`, the raw observations and
their costs) and the epoch after the algorithm's update (:meth:`Callback.after_update`, which
returns its columns of the epoch's progress.csv row); its state goes into the run's checkpoint
under its own key. The evolutionary step (:class:`~evosafe.evolution.callback.EvolutionCallback`)
is one; a user's own (a curriculum, an extra log) is another, appended to
``Trainer.callbacks`` before training. Stable-Baselines3's callbacks are the model; these are
fewer, since a callback here cannot stop or reorder the loop.
"""

from __future__ import annotations

import numpy as np


class Callback:
    """Base class: every method does nothing. ``key`` names the callback's part of the checkpoint
    (None: it keeps no state)."""

    key: str | None = None

    def on_step(self, obs: np.ndarray, cost: np.ndarray) -> None:
        """After every rollout step: the raw (unnormalised) observations the agent acted on and
        the costs they paid, shaped (num_envs, obs_dim) and (num_envs, k). Overridden only where
        needed: the rollout calls it on the hot path."""

    def after_update(self, trainer, data: dict) -> dict:
        """After the algorithm's update and before the weights are checked for NaN; ``data``:
        the epoch's finished rollout buffer. Returns columns for the epoch's row."""
        return {}

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, s: dict) -> None:
        pass

    def close(self) -> None:
        pass


def step_hooks(callbacks) -> list:
    """The ``on_step`` methods the rollout must call: only those a callback overrides."""
    return [cb.on_step for cb in callbacks if type(cb).on_step is not Callback.on_step]
