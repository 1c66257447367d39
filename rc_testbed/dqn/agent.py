"""DQN (Mnih et al. 2015) for the arena: config, epsilon schedule, TD targets, agent, checkpoints.

Why our own compact DQN in torch rather than stable-baselines3: the project
already depends on torch, SB3 is not installed, and the whole algorithm is a
page (a replay ring, two MLPs, one loss); owning it keeps the report's choices
(1,000 observed frames, 25,000-frame checkpoints, loss history) explicit and the
checkpoints plain state dicts loadable with `torch.load(weights_only=True)`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from rc_testbed.atomic import save_torch_atomic
from rc_testbed.config import from_dict
from rc_testbed.dqn.actions import N_ACTIONS, ActionConfig
from rc_testbed.dqn.demonstrations import DEMONSTRATORS, large_margin_loss
from rc_testbed.dqn.env import state_dim
from rc_testbed.dqn.network import QNetwork
from rc_testbed.dqn.recurrent import RecurrentQNetwork, sequence_targets
from rc_testbed.policy.checkpoint import FORMAT as POLICY_FORMAT
from rc_testbed.policy.checkpoint import CheckpointMismatch, read_torch_file

GREEDY_NETWORKS = ("target", "online")


@dataclass(frozen=True)
class DQNConfig:
    """Everything a training run needs; saved as config.json and inside every checkpoint."""

    # Environment frames (control steps, 40 ms each) to train for. With the rule's demonstrations, over
    # 5 seeds, 200,000 put every seed above the rule (IQM 48.7 m) and 100,000 four of five (47.8 m);
    # a run is 6-7 min with two at once on 2 cores (README).
    frames: int = 200_000
    observe_frames: int = 1_000  # frames of pure exploration before the first update (the report's 1000)
    n_envs: int = 8  # arena copies stepped together (more decorrelated data per network forward pass)
    hidden: tuple[int, ...] = (256, 256)  # the report compared 128x128 .. 1024x1024; 256x256 looked best
    dropout: float = 0.0  # the report used 0.2 on the second layer
    lr: float = 5e-4  # Adam
    batch_size: int = 128
    gamma: float = 0.99  # discount per 40 ms step: a ~4 s horizon (about 9 m driven), past the sensors' 5 m
    n_step: int = 3  # n-step returns: r_t + ... + gamma^(n-1) r_t+n-1 + gamma^n Q(s_t+n)
    history: int = 3  # frames in the state: 1 = the current readings, k adds k - 1 rates (env.with_rates)
    last_action: bool = False  # the previous action's one-hot ends the state (the wheels lag the command)
    # The hand rule's action on the current readings, as a one-hot at the state's end (after
    # last_action's): advice the agent can follow from the start and learn where to overrule.
    rule_feature: bool = False
    # Control steps each decision holds its action for (Atari's frame skip): 2 = a decision every 80 ms.
    # gamma stays per control step, so a decision is discounted by gamma ** action_repeat and the horizon
    # in seconds is unchanged. Without demonstrations, over 5 seeds, 4 gave an IQM of 39.6 m against
    # 31.5 m for 1; with them, 2 gave 47.8 m against 40.9 m for 4 (README), and the hand rule itself
    # drives further deciding every 2 steps than every 1, 3 or 4.
    action_repeat: int = 2
    # Reading rates per control step whatever the decision interval (True), or per decision (False:
    # k times larger with held actions, so they clip at closing speeds over 1.5 m/s). Over 5 seeds
    # True scored an IQM of 34.5 m against 39.6 m (README), so the saturating rates stay the default.
    rates_per_step: bool = False
    lr_end: float | None = 5e-5  # linear decay of the learning rate to this by the last frame (None: constant)
    buffer_capacity: int = 100_000  # transitions: a whole default run (a decision is action_repeat frames)
    frames_per_update: int = 2  # one gradient step per this many transitions (copy-decisions) stored
    target_update_every: int = 1_000  # updates between hard target copies (used when tau is None)
    tau: float | None = 0.005  # Polyak rate per update (None: hard copies every target_update_every)
    double_dqn: bool = True  # the online net picks the next action, the target net values it
    mirror: bool = False  # mirror a random half of every batch (left <-> right; replay.mirror_half)
    # Fraction of exploring steps that take the hand rule's action instead of a uniform one: data that
    # survives long enough to show late crashes (as DQfD-style demonstrations do); greedy steps are the agent's.
    rule_exploration: float = 0.0
    # Deep Q-learning from Demonstrations (Hester et al. 2018; dqn/demonstrations.py): the hand rule
    # drives `demo_frames` control steps in arena copies of its own before training, kept apart from
    # the agent's replay; `pretrain_updates` updates learn from them alone, then `demo_ratio` of every
    # batch is theirs, and on those a large-margin loss (weight `margin_weight`) asks the rule's action
    # to be worth `margin` more than any other. 0 demo frames: plain DQN (pretrain_updates then do
    # nothing). Over 5 seeds (README) the demonstrations took the IQM from 37.7 m to 40.9 m at 4 steps
    # a decision, and from 33.8 m to 47.8 m at 2.
    demo_frames: int = 20_000
    pretrain_updates: int = 2_000
    demo_ratio: float = 0.25
    margin: float = 0.8
    margin_weight: float = 1.0
    # Who demonstrates: "rule", the hand rule the agent is scored against, or "planner", the privileged
    # planner (dqn/privileged.py), which sees every obstacle's true state while the agent acts on its
    # rays alone (a teacher that sees more, as in learning by cheating). The planner's choices rest on
    # what the rays do not show: over 5 seeds its demonstrations scored 24.9 m against the rule's 40.5 m
    # (README), so the rule stays the default.
    demonstrator: str = "rule"
    # GRU size of a recurrent Q-network (0: the MLP). It carries a memory between decisions and
    # trains on stored episodes: windows of burn_in decisions that only warm it up, then
    # sequence_length decisions with a loss, sequences_per_batch windows an update (recurrent.py).
    recurrent: int = 0
    sequence_length: int = 16
    burn_in: int = 8
    sequences_per_batch: int = 16
    # The network a trained agent drives with (evaluation, compare, play, the scored checkpoint):
    # "online", the latest weights, or "target", the Polyak average of its last few hundred updates
    # (tau; with hard copies, the last copy). Training always explores with the online network. The
    # averaged weights scored 3.5-5.5 m higher on the held-out episodes of four 5-seed sweeps, and
    # 4.3 m lower on 20 validation episodes of the defaults' sweep: no gain beyond the episodes' spread.
    greedy_network: str = "online"
    huber_delta: float = 1.0
    grad_clip: float = 10.0
    epsilon_start: float = 1.0
    epsilon_end: float = 0.02
    epsilon_decay_frames: int = 40_000  # linear decay after the observation phase
    checkpoint_every: int = 25_000  # frames (the report's 25,000)
    eval_every: int = 10_000  # frames between greedy evaluations
    eval_episodes: int = 5
    eval_seed: int = 10_000  # evaluation episodes use seeds eval_seed, eval_seed + 1, ...
    eval_time_limit_s: float = 20.0
    loss_window: int = 250  # updates averaged per loss-log row
    seed: int = 0
    # arena/obstacle_avoid keywords. No survival bonus: the reward is the forward distance (and the crash
    # penalty), as the score is; with the bonus, stopping until "immobilized" paid better than driving.
    task_kwargs: dict = field(default_factory=lambda: {"survival_bonus": 0.0})
    actions: ActionConfig = field(default_factory=ActionConfig)

    def __post_init__(self):
        object.__setattr__(self, "hidden", tuple(int(h) for h in self.hidden))
        if isinstance(self.actions, dict):
            object.__setattr__(self, "actions", ActionConfig(**self.actions))
        if not self.hidden or min(self.hidden) < 1:
            raise ValueError(f"hidden must be positive layer sizes, got {self.hidden}")
        if not 0 <= self.epsilon_end <= self.epsilon_start <= 1:
            raise ValueError("need 0 <= epsilon_end <= epsilon_start <= 1")
        if self.tau is not None and not 0 < self.tau <= 1:
            raise ValueError(f"tau must be in (0, 1], got {self.tau}")
        if self.frames < 1 or self.observe_frames < 0:
            raise ValueError("frames must be >= 1 and observe_frames >= 0")
        if self.action_repeat < 1:
            raise ValueError(f"action_repeat must be >= 1, got {self.action_repeat}")
        if self.n_step < 1 or self.history < 1:
            raise ValueError(f"n_step and history must be >= 1, got {self.n_step} and {self.history}")
        if not 0 <= self.rule_exploration <= 1:
            raise ValueError(f"rule_exploration must be in [0, 1], got {self.rule_exploration}")
        if self.recurrent < 0 or self.sequence_length < 1 or self.burn_in < 0 or self.sequences_per_batch < 1:
            raise ValueError("need recurrent >= 0, sequence_length >= 1, burn_in >= 0 and sequences_per_batch >= 1")
        if self.demo_frames < 0 or self.pretrain_updates < 0 or self.margin < 0 or self.margin_weight < 0:
            raise ValueError("demo_frames, pretrain_updates, margin and margin_weight must be >= 0")
        if self.demonstrator not in DEMONSTRATORS:
            raise ValueError(f"demonstrator must be one of {DEMONSTRATORS}, got {self.demonstrator!r}")
        if not 0 <= self.demo_ratio < 1:
            raise ValueError(f"demo_ratio must be in [0, 1), got {self.demo_ratio}")
        if self.demo_frames and (self.recurrent or self.mirror):
            # The demonstrations are transitions, not the recurrent network's stored episodes, and
            # the rule's mirror image is not the rule (see rule_feature below).
            raise ValueError(
                "demonstrations (demo_frames > 0, the default) train the MLP without mirror: "
                "set demo_frames=0 for a recurrent or mirrored agent"
            )
        if self.rule_feature and self.mirror:
            # The rule breaks a tie between the side rays to the left, so its mirror is not itself.
            raise ValueError("rule_feature trains without mirror (the rule's mirror image is not the rule)")
        if self.recurrent and (self.mirror or self.dropout > 0):
            raise ValueError("a recurrent Q-network (recurrent > 0) trains without mirror and dropout")
        if self.greedy_network not in GREEDY_NETWORKS:
            raise ValueError(f"greedy_network must be one of {GREEDY_NETWORKS}, got {self.greedy_network!r}")
        if self.lr_end is not None and not 0 < self.lr_end <= self.lr:
            raise ValueError(f"lr_end must be in (0, lr], got {self.lr_end}")

    def to_dict(self) -> dict:
        out = asdict(self)
        out["hidden"] = list(self.hidden)
        return out

    @classmethod
    def from_dict(cls, data: dict) -> DQNConfig:
        # Lenient on purpose: agents saved by older versions may carry settings since retired.
        known = {f.name for f in dataclasses.fields(cls)}
        # Settings added later default to what older runs did, whatever today's defaults are.
        data = {**LEGACY_DEFAULTS, **data}
        return from_dict(cls, {k: v for k, v in data.items() if k in known})


# What a run saved before these fields existed did: 1-step returns, the current readings only.
LEGACY_DEFAULTS = {
    "n_step": 1,
    "history": 1,
    "lr_end": None,
    "mirror": False,
    "last_action": False,
    "rule_exploration": 0.0,
    "action_repeat": 1,
    "rates_per_step": False,
    "recurrent": 0,
    "greedy_network": "online",
    "rule_feature": False,
    "demo_frames": 0,
    "pretrain_updates": 0,
    "demonstrator": "rule",
}


def lr_at(frame: int, config: DQNConfig) -> float:
    """Learning rate at `frame`: constant, or linear from lr (first update) to lr_end (last frame)."""
    if config.lr_end is None:
        return config.lr
    span = max(1, config.frames - config.observe_frames)
    fraction = min(1.0, max(0.0, (frame - config.observe_frames) / span))
    return config.lr + fraction * (config.lr_end - config.lr)


def rate_steps(config: DQNConfig) -> int:
    """Control steps between the frames the state's rates are taken over, as `with_rates` divides them."""
    return config.action_repeat if config.rates_per_step else 1


def decision_gamma(config: DQNConfig) -> float:
    """The discount of one decision: gamma per control step, over the action_repeat steps it lasts."""
    return config.gamma**config.action_repeat


def epsilon_at(frame: int, config: DQNConfig) -> float:
    """Exploration rate at `frame`: 1 while observing, then linear down to epsilon_end."""
    if frame < config.observe_frames:
        return config.epsilon_start
    fraction = min(1.0, (frame - config.observe_frames) / max(1, config.epsilon_decay_frames))
    return config.epsilon_start + fraction * (config.epsilon_end - config.epsilon_start)


def epsilon_greedy(
    greedy: np.ndarray, epsilon: float, rng: np.random.Generator, exploratory: np.ndarray | None = None
) -> np.ndarray:
    """Each copy's greedy action, or with probability epsilon its entry of `exploratory` (default:
    uniform over the actions)."""
    explore = rng.random(len(greedy)) < epsilon
    if exploratory is None:
        exploratory = rng.integers(0, N_ACTIONS, len(greedy))
    return np.where(explore, exploratory, greedy)


def td_targets(rewards, terminals, next_q_target, gamma: float, next_q_online=None, steps=None) -> torch.Tensor:
    """r + gamma^steps (1 - terminal) Q'(s', a*): a* = argmax of the online net (double DQN) or of Q'.

    rewards, terminals, steps (B,) (steps: frames from s to s', 1 when None); next_q_* (B, n_actions).
    """
    chooser = next_q_online if next_q_online is not None else next_q_target
    best = chooser.argmax(dim=1, keepdim=True)  # (B, 1)
    discount = gamma if steps is None else gamma**steps
    return rewards + discount * (1.0 - terminals) * next_q_target.gather(1, best).squeeze(1)


def soft_update(target: torch.nn.Module, online: torch.nn.Module, tau: float) -> None:
    """target <- tau * online + (1 - tau) * target (tau = 1: a hard copy)."""
    with torch.no_grad():
        for t, o in zip(target.parameters(), online.parameters()):
            t.mul_(1.0 - tau).add_(o, alpha=tau)


class GreedyPolicy:
    """A trained agent's greedy policy, with the action set and state history it was trained with.

    `run_episode` reads `actions`, `history` and `last_action` from it; the agent itself stays
    stateless, and a recurrent agent's memory lives here, reset by `begin_episode`.
    """

    def __init__(self, agent: DQNAgent, network: str | None = None):
        """`network` ("target" or "online") overrides the one the agent's config names."""
        self.agent = agent
        self.network = agent.config.greedy_network if network is None else network
        agent.network(self.network)  # refuses an unknown name now, not at the first decision
        self.actions = agent.config.actions
        self.history = agent.config.history
        self.last_action = agent.config.last_action
        self.rule_feature = agent.config.rule_feature
        self.action_repeat = agent.config.action_repeat
        self.rate_steps = rate_steps(agent.config)
        self.task_kwargs = dict(agent.config.task_kwargs)
        self._memory: torch.Tensor | None = None  # a recurrent agent's GRU state in this episode

    def begin_episode(self) -> None:
        """A recurrent agent forgets the last episode (run_episode calls this first)."""
        self._memory = None

    def __call__(self, state) -> int:
        if not self.agent.config.recurrent:
            return self.agent.greedy(state, self.network)
        if self._memory is None:
            self._memory = self.agent.initial_memory(1)
        action, self._memory = self.agent.act_recurrent(
            np.atleast_2d(state), self._memory, 0.0, None, network=self.network
        )
        return int(action[0])


class DQNAgent:
    """Online and target Q-networks with their optimiser; stateless apart from the update count."""

    def __init__(self, config: DQNConfig):
        self.config = config
        torch.manual_seed(config.seed)
        dim = state_dim(config.history, config.last_action, config.rule_feature)
        self.online: torch.nn.Module
        self.target: torch.nn.Module
        if config.recurrent:
            self.online = RecurrentQNetwork(dim, N_ACTIONS, config.hidden, config.recurrent)
            self.target = RecurrentQNetwork(dim, N_ACTIONS, config.hidden, config.recurrent)
        else:
            self.online = QNetwork(dim, N_ACTIONS, config.hidden, config.dropout)
            self.target = QNetwork(dim, N_ACTIONS, config.hidden, config.dropout)
        self.target.load_state_dict(self.online.state_dict())
        self.target.eval()
        self.optimizer = torch.optim.Adam(self.online.parameters(), lr=config.lr)
        self.updates = 0

    def network(self, name: str) -> torch.nn.Module:
        """The "online" or the "target" network."""
        if name not in GREEDY_NETWORKS:
            raise ValueError(f"network must be one of {GREEDY_NETWORKS}, got {name!r}")
        return self.online if name == "online" else self.target

    @torch.no_grad()
    def q_values(self, states: np.ndarray, network: str = "online") -> np.ndarray:
        net = self.network(network)
        dropout = net is self.online and self.config.dropout > 0  # only dropout differs in train mode
        if dropout:
            self.online.eval()
        q = net(torch.as_tensor(np.atleast_2d(states), dtype=torch.float32)).numpy()
        if dropout:
            self.online.train()
        return q  # (n, n_actions)

    def act(
        self, states: np.ndarray, epsilon: float, rng: np.random.Generator, exploratory: np.ndarray | None = None
    ) -> np.ndarray:
        """Epsilon-greedy action indices for a batch of states (n, state_dim); an exploring copy
        takes its entry of `exploratory` (default: uniform over the actions)."""
        return epsilon_greedy(self.q_values(states).argmax(axis=1), epsilon, rng, exploratory)

    def greedy(self, state: np.ndarray, network: str = "online") -> int:
        return int(self.q_values(state, network)[0].argmax())

    def initial_memory(self, n: int) -> torch.Tensor:
        """A recurrent network's memory at the start of n episodes: zeros (1, n, recurrent)."""
        return torch.zeros(1, n, self.config.recurrent)

    @torch.no_grad()
    def act_recurrent(
        self,
        states: np.ndarray,
        memory: torch.Tensor,
        epsilon: float,
        rng: np.random.Generator | None,
        exploratory: np.ndarray | None = None,
        network: str = "online",
    ) -> tuple[np.ndarray, torch.Tensor]:
        """Epsilon-greedy actions of the recurrent network for (n, state_dim) states, one decision
        each, and its new (1, n, recurrent) memory (the memory advances whatever is explored)."""
        net = self.network(network)
        q, memory = net(torch.as_tensor(states, dtype=torch.float32)[:, None, :], memory)
        greedy = q[:, 0].argmax(dim=1).numpy()
        if epsilon <= 0 or rng is None:
            return greedy, memory
        return epsilon_greedy(greedy, epsilon, rng, exploratory), memory

    def update(self, batch: dict[str, np.ndarray]) -> float:
        """One gradient step on the Huber TD loss (plus the large-margin loss on the transitions a `demo`
        mask flags); syncs the target net as configured. Returns the loss."""
        if "mask" in batch:
            return self._update_sequences(batch)
        c = self.config
        s = torch.as_tensor(batch["states"])
        a = torch.as_tensor(batch["actions"])
        r = torch.as_tensor(batch["rewards"])
        s2 = torch.as_tensor(batch["next_states"])
        done = torch.as_tensor(batch["terminals"])
        steps = torch.as_tensor(batch["steps"]) if "steps" in batch else None
        q_all = self.online(s)
        q = q_all.gather(1, a[:, None]).squeeze(1)  # (B,)
        with torch.no_grad():
            next_online = self.online(s2) if c.double_dqn else None
            target = td_targets(r, done, self.target(s2), decision_gamma(c), next_online, steps)
        loss = F.huber_loss(q, target, delta=c.huber_delta)
        if "demo" in batch and batch["demo"].any():
            demo = torch.as_tensor(batch["demo"])
            loss = loss + c.margin_weight * large_margin_loss(q_all[demo], a[demo], c.margin)
        return self._descend(loss)

    def _update_sequences(self, batch: dict[str, np.ndarray]) -> float:
        """The recurrent network's step: both networks over each window from a zero memory, the
        loss on the decisions after the burn-in (recurrent.EpisodeReplay.sample's `mask`)."""
        c = self.config
        b = {key: torch.as_tensor(value) for key, value in batch.items()}
        q_all, _ = self.online(b["states"])  # (B, W, A)
        q = q_all.gather(2, b["actions"][..., None]).squeeze(2)  # (B, W)
        with torch.no_grad():
            target_q, _ = self.target(b["states"])
            target = sequence_targets(target_q, q_all.detach() if c.double_dqn else None, b, decision_gamma(c))
        mask = b["mask"]
        return self._descend(F.huber_loss(q[mask], target[mask], delta=c.huber_delta))

    def _descend(self, loss: torch.Tensor) -> float:
        """One clipped Adam step on `loss`, then the target sync; returns the loss."""
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(self.online.parameters(), self.config.grad_clip)
        self.optimizer.step()
        self.updates += 1
        self.sync_target()
        return float(loss.detach())

    def set_lr(self, lr: float) -> None:
        for group in self.optimizer.param_groups:
            group["lr"] = lr

    def sync_target(self) -> None:
        """Polyak every update, or a hard copy every `target_update_every` updates."""
        if self.config.tau is not None:
            soft_update(self.target, self.online, self.config.tau)
        elif self.updates % self.config.target_update_every == 0:
            self.target.load_state_dict(self.online.state_dict())

    # ----- checkpoints -------------------------------------------------------------
    def save(self, path, frame: int) -> Path:
        """State dicts plus the config as plain types: loadable with torch.load(weights_only=True)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        payload = {
            "online": self.online.state_dict(),
            "target": self.target.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "config": self.config.to_dict(),
            "frame": int(frame),
            "updates": int(self.updates),
        }
        save_torch_atomic(payload, path)
        return path

    @classmethod
    def load(cls, path) -> DQNAgent:
        """An agent from `save`'s file; CheckpointMismatch (one line) for any other file."""

        payload = read_torch_file(path, "a DQN checkpoint")
        keys = {"online", "target", "optimizer", "config", "updates"}
        if not isinstance(payload, dict) or not keys <= set(payload):
            if isinstance(payload, dict) and payload.get("format") == POLICY_FORMAT:
                raise CheckpointMismatch(
                    f"{path} is a driving-policy checkpoint (from `rc-testbed train`), not a "
                    "DQN one: give a checkpoint written by `rc-testbed dqn train`"
                )
            raise CheckpointMismatch(f"{path} is not a DQN checkpoint (from `rc-testbed dqn train`)")
        try:
            agent = cls(DQNConfig.from_dict(payload["config"]))
            agent.online.load_state_dict(payload["online"])
            agent.target.load_state_dict(payload["target"])
            agent.optimizer.load_state_dict(payload["optimizer"])
        except (TypeError, ValueError, KeyError, RuntimeError) as err:
            detail = (str(err).strip().splitlines() or [type(err).__name__])[0][:160]
            raise CheckpointMismatch(f"{path} holds a DQN checkpoint this version cannot load ({detail})") from err
        agent.updates = int(payload["updates"])
        return agent
