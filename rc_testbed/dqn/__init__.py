"""DQN obstacle avoidance in `arena/obstacle_avoid` (the student report's game, issue 9).

    from rc_testbed.dqn import DQNConfig, SweepConfig, run_sweep, train
    summary = train(DQNConfig(frames=100_000), "runs/dqn")
    results = run_sweep(SweepConfig(seeds=5, workers=2), "runs/dqn_sweep")  # IQM with 95 % CIs

Modules: actions (discrete action -> command), env (compact state, batched
stepping), replay (ring buffer), network (Q MLP), agent (DQN, checkpoints),
train (loop and logs), baselines (random, rule, comparison), play (video),
plots (the report's three figures and the sweep's curve), scores (IQM and
stratified bootstrap intervals), report (held-out scoring, results table),
sweep (one run per seed, resumable).
"""

from rc_testbed.dqn.actions import ACTION_NAMES, N_ACTIONS, ActionConfig, action_to_command
from rc_testbed.dqn.agent import DQNAgent, DQNConfig, epsilon_at, soft_update, td_targets
from rc_testbed.dqn.baselines import RandomPolicy, format_scores, median_distances, rule_action, score_policies
from rc_testbed.dqn.env import STATE_DIM, VecArena, run_episode, state_vector
from rc_testbed.dqn.replay import NStepWindows, ReplayBuffer
from rc_testbed.dqn.scores import confidence_interval, iqm, stratified_bootstrap
from rc_testbed.dqn.sweep import SweepConfig, run_sweep
from rc_testbed.dqn.train import evaluate_greedy, train

__all__ = [
    "ACTION_NAMES",
    "N_ACTIONS",
    "ActionConfig",
    "action_to_command",
    "DQNAgent",
    "DQNConfig",
    "epsilon_at",
    "soft_update",
    "td_targets",
    "RandomPolicy",
    "format_scores",
    "median_distances",
    "rule_action",
    "score_policies",
    "STATE_DIM",
    "VecArena",
    "run_episode",
    "state_vector",
    "NStepWindows",
    "ReplayBuffer",
    "confidence_interval",
    "iqm",
    "stratified_bootstrap",
    "SweepConfig",
    "run_sweep",
    "evaluate_greedy",
    "train",
]
