"""The evolutionary step in the trainer's loop, step 7 included: the transfer.

:class:`~evosafe.evolution.step.EvolutionStep` runs steps 1-6 of a generation and leaves the
agent unchanged; this callback runs it when due, applies step 7 (the chosen individual into the
agent, then a reset of the policy's Adam moments, which belonged to the old weights), writes the
generation's row to ``evolution.csv`` and gives the ``Evo/*`` columns of every epoch's row.
"""

from __future__ import annotations

import os

from ..callbacks import Callback
from ..logging import CSVLog
from .population import transfer
from .step import EvolutionStep


class EvolutionCallback(Callback):
    """``step``: the run's evolutionary step; ``tau``: ``transfer_tau`` (1: the chosen
    individual replaces the agent's policy, < 1: a soft update toward it); ``run_dir``: where
    ``evolution.csv`` goes."""

    key = "evolution"  # the checkpoint's key, as before callbacks

    def __init__(self, step: EvolutionStep, tau: float, run_dir: str):
        self.step, self.tau, self.run_dir = step, tau, run_dir
        self.log = None

    def on_step(self, obs, cost) -> None:
        self.step.hook(obs, cost)  # the unsafe states enter the cost buffer B_C

    def after_update(self, trainer, data: dict) -> dict:
        gen = self.evolve(trainer, data["obs"]) if self.step.ready(trainer.epoch) else None
        return self.step.progress_columns(gen)

    def evolve(self, trainer, rollout_obs):
        """One generation (steps 1-6), then step 7 into ``trainer``'s agent; its row goes to
        ``evolution.csv``. Returns the :class:`~evosafe.evolution.Generation`."""
        gen = self.step.run(trainer.epoch, rollout_obs)
        if gen.chosen is not None:
            transfer(trainer.agent.actor, gen.winner, self.tau)
            trainer.algo.reset_actor_optimizer()
        if self.log is None:
            self.log = CSVLog(os.path.join(self.run_dir, "evolution.csv"))
        self.log.write(gen.row())
        return gen

    def state_dict(self) -> dict:
        return self.step.state_dict()

    def load_state_dict(self, s: dict) -> None:
        self.step.load_state_dict(s)

    def close(self) -> None:
        self.step.close()
