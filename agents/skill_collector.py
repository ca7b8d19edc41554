"""DIAYN's experience collected in a second process while the learner takes its gradient steps.

With ``DiaynConfig.collector = "process"`` the skills agent (paper II-B, IV-B) runs on two
processes: this machine's two cores. The *collector* process owns the env (one libsumo
simulation, :func:`agents.diayn.make_skill_env` in SB3's ``Monitor`` and ``DummyVecEnv``, as SB3
wraps the inline run's env) and a numpy copy of the actor
(:class:`agents.networks.NumpySkillActor`); the *learner* process holds the
:class:`agents.diayn.DIAYN` model, whose env is a :class:`CollectorVecEnv`: SB3's own loop
(``collect_rollouts``, the callbacks, ``_store_transition``, ``train``) runs unchanged over the
transitions the collector sends, so everything SB3 and the episode log do with a transition
(replay buffer, counters, episode rows, checkpoints) is what they do inline.

The lock-step schedule (deterministic, by counts, never by timing)
-------------------------------------------------------------------
SB3 collects ``train_freq`` transitions (a *block*), then takes ``gradient_steps`` updates (a
*training phase*, from ``learning_starts`` on), in turn. Here, with W_b the actor after training
phase b (W_b = the initial actor for b < 0) and L the collector's lead
(``DiaynConfig.collector_lead_blocks``, 1 by default):

* the collector collects block b with W_(b-1-L) and sends it;
* at the start of SB3's rollout b the learner sends W_(b-1) (the actor inline collection would
  use for block b) for block b+L, receives block b, and SB3 stores it; training phase b follows
  while the collector collects the blocks up to b+L.

So the two processes work at once, the learner's phase b on blocks 0..b (what phase b trains on
inline), and the number of gradient steps per transition is SB3's, exactly: the learner runs
SB3's ``learn`` loop and only the source of the transitions changes. The one difference from the
inline run: block b is collected with W_(b-1-L) instead of W_(b-1), an actor L training phases
older, i.e. at most K = L ``gradient_steps`` updates (``max_staleness_updates``, checked on
every block: :class:`CollectorVecEnv` raises if it were ever exceeded). L = 1 is the tightest
schedule that lets the two work at once; a longer lead lets either process fall behind by a few
blocks (a busy machine's scheduling) without stopping the other, for a staler actor. Which weights act at which transition is fixed by the schedule, and the
collector's random streams (env, skills, action noise, the warm-up's uniform actions, the
policy's Gaussian samples) are seeded from the config's seed, so two runs of one seed give the
same transitions, updates and logs. They are not the inline run's (another actor acts).

Before ``learning_starts`` the collector acts uniformly at random (SB3's warm-up, from its own
seeded copy of the action space) unless ``random_warmup`` is off; after it, it samples
tanh(mu + sigma eps) as :meth:`agents.diayn.DIAYN._sample_action` does inline, and builds the
(executed action, buffer action) pair as SB3 does.

Stopping: Ctrl-C (SIGINT to the whole process group) is left to the learner, which closes the
env: the collector is told to stop and is terminated if it has not within
:data:`STOP_TIMEOUT_S`. A collector whose learner is gone sees its pipe closed and exits. A
process run cannot be resumed: its checkpoints hold the learner's state, not the episode in
flight in the collector (:func:`agents.train.train_skills` refuses ``resume``).

Classes
-------
CollectorVecEnv
    The learner's VecEnv: serves the collector's transitions to SB3's loop, exchanges blocks
    and weights at each rollout's start.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import pickle
import signal
import time
import traceback
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from .networks import NumpySkillActor

__all__ = ["START_METHOD", "STOP_TIMEOUT_S", "CollectorVecEnv"]

START_METHOD = "forkserver"
"""Start method of the collector process (no torch threads or libsumo state inherited)."""
STOP_TIMEOUT_S = 5.0
"""Seconds a closed collector gets to stop before it is terminated."""
WAIT_POLL_S = 0.0005
"""Seconds between two looks of a waiting collector for the learner's next message. It sleeps
instead of blocking in ``recv``: a reader blocked on the pipe is woken by the learner's write,
and Linux then tends to run it on the learner's core, preempting the learner inside that write
for the collector's whole block; a sleeper wakes on its own timer, wherever a core is free.
The collector has slack (its block is cheaper than the learner's training phase), so the
interval's latency is absorbed."""

Transition = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[dict]]
"""``(action, buffer_action, new_obs, rewards, dones, infos)`` of one step of the VecEnv."""


def scale_action(action: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """SB3's ``BasePolicy.scale_action``: [low, high] -> [-1, 1]."""
    return 2.0 * ((action - low) / (high - low)) - 1.0


def unscale_action(scaled: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """SB3's ``BasePolicy.unscale_action``: [-1, 1] -> [low, high]."""
    return low + (0.5 * (scaled + 1.0) * (high - low))


class _Collector:
    """The collector process's state: the env, the action space and the generators."""

    def __init__(
        self,
        env_fn: Callable[[], gym.Env],
        seed: int,
        learning_starts: int,
        random_warmup: bool,
    ) -> None:
        self.env = DummyVecEnv([lambda: Monitor(env_fn())])
        self.env.seed(seed)  # as SB3's set_random_seed seeds the inline run's env
        self.action_space = self.env.action_space
        self.action_space.seed(seed)
        self.action_rng = np.random.default_rng(seed)
        self.learning_starts = learning_starts
        self.random_warmup = random_warmup
        self.num_timesteps = 0
        self.obs = self.env.reset()

    def action(self, actor: NumpySkillActor) -> tuple[np.ndarray, np.ndarray]:
        """(executed action, buffer action) of the next step, as DIAYN's ``_sample_action``."""
        space = self.action_space
        low, high = space.low, space.high
        if self.random_warmup and self.num_timesteps < self.learning_starts:
            unscaled = np.array([space.sample()])
        else:
            obs = np.asarray(self.obs, dtype=np.float32).reshape(1, -1)
            eps = self.action_rng.standard_normal((1, space.shape[0]))
            squashed = actor.squashed(obs, eps.astype(np.float32))
            unscaled = np.clip(unscale_action(squashed, low, high), low, high)
        buffer_action = scale_action(unscaled, low, high)
        return unscale_action(buffer_action, low, high), buffer_action

    def block(self, actor: NumpySkillActor, steps: int) -> list[Transition]:
        """``steps`` transitions acted by ``actor``."""
        out: list[Transition] = []
        for _ in range(steps):
            action, buffer_action = self.action(actor)
            new_obs, rewards, dones, infos = self.env.step(action)
            out.append((action, buffer_action, new_obs, rewards, dones, infos))
            self.obs = new_obs
            self.num_timesteps += 1
        return out


def _collect(
    conn: Any,
    env_fn: Callable[[], gym.Env],
    seed: int,
    learning_starts: int,
    random_warmup: bool,
) -> None:
    """The collector process: a block for every ``("collect", n_updates, actor, steps)`` message
    (sent back as ``("block", n_updates, transitions)``) until ``("stop",)`` or a closed pipe;
    an error is sent as ``("error", exception, traceback)`` (a ``RuntimeError`` naming it if the
    exception does not pickle)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the learner's to handle
    torch.set_num_threads(1)
    collector = None
    try:
        collector = _Collector(env_fn, seed, learning_starts, random_warmup)
        conn.send(("ready", collector.obs))
        while True:
            while not conn.poll():  # see WAIT_POLL_S
                time.sleep(WAIT_POLL_S)
            message = conn.recv()
            if message[0] == "stop":
                break
            _, n_updates, actor, steps = message
            conn.send(("block", n_updates, collector.block(actor, steps)))
    except (EOFError, BrokenPipeError):  # the learner is gone
        pass
    except Exception as exc:
        trace = traceback.format_exc()
        with contextlib.suppress(OSError, ValueError):
            try:
                conn.send(("error", exc, trace))
            except (pickle.PicklingError, TypeError, AttributeError):
                conn.send(("error", RuntimeError(f"{type(exc).__name__}: {exc}"), trace))
    finally:
        if collector is not None:
            collector.env.close()
        conn.close()


class CollectorVecEnv(VecEnv):
    """One env stepped in a collector process, as a VecEnv for SB3's loop in the learner.

    :meth:`exchange` (called by :meth:`agents.diayn.DIAYN.collect_rollouts` at each rollout's
    start) sends the actor's weights for the block after next and receives the next block;
    :meth:`next_actions` (DIAYN's ``_sample_action``) hands out the actions the collector took,
    and :meth:`step` the results, one transition at a time. See the module docstring.

    Parameters
    ----------
    env_fn
        Builds the env in the collector process (picklable: a module-level function or a
        ``functools.partial`` of one).
    observation_space, action_space
        The env's spaces (the learner's model is built on them).
    seed
        Seed of the collector's env, action space and Gaussian samples.
    learning_starts, random_warmup
        SB3's warm-up: uniformly random actions for the first ``learning_starts`` steps when
        ``random_warmup``.
    lead_blocks
        Blocks the collector runs ahead (L of the module docstring), an integer >= 1.
    start_method
        Of the collector process (:data:`START_METHOD`).
    """

    def __init__(
        self,
        env_fn: Callable[[], gym.Env],
        observation_space: gym.spaces.Space,
        action_space: gym.spaces.Space,
        seed: int,
        learning_starts: int,
        random_warmup: bool,
        lead_blocks: int = 1,
        start_method: str = START_METHOD,
    ) -> None:
        if not (isinstance(lead_blocks, int) and lead_blocks >= 1):
            raise ValueError(f"CollectorVecEnv lead_blocks = {lead_blocks!r}: expected >= 1")
        super().__init__(1, observation_space, action_space)
        self.lead_blocks = lead_blocks
        context = multiprocessing.get_context(start_method)
        self._conn, child = context.Pipe()
        self._process = context.Process(
            target=_collect,
            args=(child, env_fn, seed, learning_starts, random_warmup),
            name="skill-collector",
            daemon=True,
        )
        self._process.start()
        child.close()
        self._first_obs: np.ndarray | None = None
        self._pending: deque[Transition] = deque()
        self._current: Transition | None = None
        self._sent_first = False
        self._closed = False
        self.blocks_received = 0
        """Blocks the collector has sent so far."""
        self.max_staleness_updates = 0
        """The largest number of updates by which a block's actor was older than the learner's
        actor when the block was stored (inline collection acts with the learner's)."""
        self.staleness_limit_updates: int | None = None
        """The bound :attr:`max_staleness_updates` is checked against: the updates of
        :attr:`lead_blocks` training phases (set by the first :meth:`exchange`)."""

    # ------------------------------------------------------------------ the hand-off
    def _receive(self, expected: str) -> tuple[Any, ...]:
        try:
            message = self._conn.recv()
        except EOFError:
            self._process.join(STOP_TIMEOUT_S)
            code = self._process.exitcode
            raise RuntimeError(f"the skill collector process stopped (exit code {code})") from None
        if message[0] == "error":  # the collector's own exception: bad input stays one line
            _, exc, trace = message
            exc.add_note(f"in the skill collector process:\n{trace}")
            raise exc
        if message[0] != expected:
            raise RuntimeError(f"the skill collector sent {message[0]!r}, expected {expected!r}")
        return message

    def _send_actor(self, actor: torch.nn.Module, n_updates: int, steps: int) -> None:
        self._conn.send(("collect", int(n_updates), NumpySkillActor.from_actor(actor), steps))

    def exchange(
        self, actor: torch.nn.Module, n_updates: int, steps: int, gradient_steps: int
    ) -> None:
        """At a rollout's start: send the learner's actor (``n_updates`` updates so far) for the
        block :attr:`lead_blocks` after the next, and receive the next block (``steps``
        transitions).

        The block must be acted by an actor at most :attr:`lead_blocks` training phases
        (``gradient_steps`` updates each) older than the learner's: ``RuntimeError`` otherwise.
        """
        if self._pending:
            raise RuntimeError(
                f"a new rollout with {len(self._pending)} transitions of the last block unused"
            )
        if not self._sent_first:  # blocks 0 .. L-1, collected by the initial actor
            self.staleness_limit_updates = self.lead_blocks * int(gradient_steps)
            for _ in range(self.lead_blocks):
                self._send_actor(actor, n_updates, steps)
            self._sent_first = True
        self._send_actor(actor, n_updates, steps)
        _, block_updates, transitions = self._receive("block")
        staleness = int(n_updates) - int(block_updates)
        limit = self.staleness_limit_updates
        if staleness < 0 or (limit is not None and staleness > limit):
            raise RuntimeError(
                f"a block acted by the actor of update {block_updates}, the learner's is at "
                f"update {n_updates}: more than {limit} updates apart"
            )
        self.max_staleness_updates = max(self.max_staleness_updates, staleness)
        self.blocks_received += 1
        self._pending.extend(transitions)

    def next_actions(self) -> tuple[np.ndarray, np.ndarray]:
        """(executed action, buffer action) of the next transition (what the collector took)."""
        if not self._pending:
            raise RuntimeError("no collected transition left: the rollout is longer than a block")
        self._current = self._pending.popleft()
        return self._current[0], self._current[1]

    # ------------------------------------------------------------------ VecEnv
    def reset(self) -> np.ndarray:
        """The first observation (the collector's env is reset once, at its start; SB3 resets
        the env of a learn() call only then)."""
        if self._first_obs is not None:
            raise RuntimeError("a collector's env is reset once: a second learn() needs a new one")
        (_, obs) = self._receive("ready")
        self._first_obs = obs
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        current = self._current
        if current is None or not np.array_equal(actions, current[0]):
            raise RuntimeError("the learner stepped with an action the collector did not take")

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict]]:
        assert self._current is not None
        _, _, new_obs, rewards, dones, infos = self._current
        self._current = None
        return new_obs, rewards, dones, infos

    def close(self) -> None:
        """Stop the collector: asked to, then terminated after :data:`STOP_TIMEOUT_S`."""
        if self._closed:
            return
        self._closed = True
        with contextlib.suppress(OSError, ValueError):
            self._conn.send(("stop",))
        self._process.join(STOP_TIMEOUT_S)
        if self._process.is_alive():
            self._process.terminate()
            self._process.join(STOP_TIMEOUT_S)
        self._conn.close()

    @property
    def collector_pid(self) -> int | None:
        """The collector process's id."""
        return self._process.pid

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """A no-op: the collector's env was seeded when it started."""
        return [None]

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        """Only ``render_mode`` (VecEnv asks it): None, the collector's env does not render."""
        if attr_name == "render_mode":
            return [None]
        raise AttributeError(f"the collector's env attribute {attr_name!r} is in another process")

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        raise AttributeError(f"the collector's env attribute {attr_name!r} is in another process")

    def env_method(
        self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any
    ) -> list[Any]:
        """Only ``episode_record`` (a checkpoint asks it): None, the collector's episode is not
        recorded (a process run is not resumed)."""
        if method_name == "episode_record":
            return [None]
        raise AttributeError(f"the collector's env method {method_name!r} is in another process")

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [issubclass(Monitor, wrapper_class)]
