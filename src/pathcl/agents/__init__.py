"""The student: actor-critic networks (Flax), PPO with GAE and the per-slot regret score (JAX, Optax)."""

from pathcl.agents.networks import GridLSTMActorCritic, LSTMState, MLPGaussianActorCritic
from pathcl.agents.ppo import PPOConfigBase, RolloutBatch, SlotStats, TrainState, create_train_state, update

__all__ = [
    "LSTMState",
    "MLPGaussianActorCritic",
    "GridLSTMActorCritic",
    "PPOConfigBase",
    "RolloutBatch",
    "SlotStats",
    "TrainState",
    "create_train_state",
    "update",
]
