"""Many sessions stepped together: one batched request per server per step, or, with
``send``/``recv``, groups of them in flight on their own (EnvPool's asynchronous
interface)."""

from __future__ import annotations

from typing import Sequence

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import scenarios as sc
from .errors import AlreadyInFlight, InvalidAction, InvalidEnvIds, NothingInFlight, RequestTimeout, UnknownSession
from .render import draw
from .spaces import WIRE_MODE, ObservationMap, action_space, check_action, check_mode, to_obs
from .transport.client import DEFAULT_TIMEOUT_S, Connection, Server
from .transport.engine import IDLE, Engine
from .transport.fast import FAILED, SOIL_FIELDS, STEPPED, WAS_RESET, BatchReply

__all__ = ["ExcavatorVectorEnv"]


class ExcavatorVectorEnv(VectorEnv):
    """``num_envs`` sessions of the straight-line scraping task (see
    :class:`~excavator_gym.env.ExcavatorEnv` for the task, spaces and rewards), stepped
    with one ``Batch`` request per server and step.

    ## Autoreset

    ``autoreset_mode=AutoresetMode.NEXT_STEP`` (the default): after a sub-environment's
    episode ends, the next ``step`` resets it (its action is ignored; reward 0, not
    terminated, not truncated), in the same batched request as the other
    sub-environments' steps. ``AutoresetMode.SAME_STEP``: a sub-environment whose episode
    ends is reset within the same ``step`` (one more request, only on steps where an
    episode ends); its returned observation is the new episode's first, and the last one
    is in ``infos["final_obs"]`` (mask ``infos["_final_obs"]``), as Gymnasium's
    ``SyncVectorEnv`` does. ``excavator_gym.sb3.ExcavatorSB3VecEnv`` uses this mode.

    ## Arguments

    - ``num_envs``: number of sessions.
    - ``endpoint``: zenoh endpoint(s) to connect to (one zenoh session reaches them all).
    - ``config``: a zenoh JSON5 config file.
    - ``server_id``: a server id, a list of them, or ``None`` for every server discovered
      through liveliness tokens. Sessions are spread round-robin over the servers.
    - ``mode``: ``"residual"`` (default) or ``"direct"``.
    - ``scenario``: one scenario for all, or a list of ``num_envs`` scenarios.
    - ``timeout``: seconds to wait for a server, default 5.
    - ``max_episode_steps``: truncate episodes after this many steps on the client (the
      server truncates at the end of the motion plus settle: 900 steps by default); ``None``
      (default) leaves it to the server. ``gymnasium.make_vec`` passes the registered 900.
    - ``autoreset_mode``: ``AutoresetMode.NEXT_STEP`` (default) or ``SAME_STEP``.
    - ``render_mode``: ``None`` or ``"rgb_array"``: ``render()`` returns one frame per
      sub-environment (a tuple, as Gymnasium's ``SyncVectorEnv``), drawn as
      :class:`~excavator_gym.env.ExcavatorEnv` draws them.
    - ``normalize``, ``last_action``: as :class:`~excavator_gym.env.ExcavatorEnv`'s (the
      scaled observation, the previous action appended; ``observation_names`` names the
      elements).
    - ``batch_size``: how many sub-environments :meth:`recv` returns (``None``, the
      default: ``num_envs``); see below.

    ``reset(seed=..., options=...)``: as :class:`~excavator_gym.env.ExcavatorEnv`'s
    (``options={"scenario": ...}`` replaces the scenarios, one or a list; other keys are
    fields merged over each scenario for that reset and its sub-environments' automatic
    resets). ``reset(seed=s)`` gives sub-environment ``i`` the episode seed ``s + i`` (or ``s[i]``
    for a list); later automatic resets draw their seeds from the vector env's generator.
    ``infos`` holds ``time_s``, ``vertical_error_m``, ``joint_error_rad``, ``command`` and
    ``reward_terms`` (``(N, 3)``: the costs of :data:`~excavator_gym.env.REWARD_TERMS`),
    each with its ``_name`` mask of the sub-environments that stepped.

    ## Asynchronous: ``async_reset``, ``send``, ``recv`` (EnvPool's interface)

    ``async_reset(seed=..., options=...)`` sends the resets without waiting;
    ``send(actions, env_ids)`` sends the actions of some sub-environments (``actions`` of
    shape ``(len(env_ids), 3)``; ``env_ids`` default: those of the last ``recv``) without
    waiting; ``recv()`` returns ``(obs, rewards, terminated, truncated, infos)`` of the
    ``batch_size`` sub-environments that were answered first, their ids in
    ``infos["env_id"]`` (ascending; the rows follow them) and the other infos keys as
    ``step``'s. With ``batch_size = num_envs / 2`` the server steps one half while the
    caller computes the other half's actions::

        venv = ExcavatorVectorEnv(16, batch_size=8, endpoint=...)
        venv.async_reset(seed=0)
        while training:
            obs, rew, term, trunc, info = venv.recv()
            venv.send(policy(obs), info["env_id"])

    Each ``send`` is one ``Batch`` request per server, in flight on its own; ``recv``
    reads whichever replies come first. Exactly-once, retries, autoreset and errors are
    ``step``'s: ``step`` is a ``send`` of every sub-environment and a ``recv`` of all of
    them, so a sub-environment's trajectory does not depend on the batching. One thing
    does: the seeds of automatic resets are drawn from the vector env's generator in the
    order the resets are sent (ids ascending within a ``send``), the same draws as
    ``step``'s when the groups are sent in id order, as the loop above does while the
    groups are answered in the order they were sent. Misuse raises before anything is
    sent or changed: :class:`~excavator_gym.errors.AlreadyInFlight` (a ``send``, or a
    ``step``, for a sub-environment whose results ``recv`` has not returned),
    :class:`~excavator_gym.errors.NothingInFlight` (``recv`` with fewer than
    ``batch_size`` sent and not received), :class:`~excavator_gym.errors.InvalidEnvIds`,
    :class:`~excavator_gym.errors.InvalidAction`. ``reset`` and ``async_reset`` first
    wait for the requests in flight and drop their results.

    ## Several servers, and one of them failing

    Each step sends one ``Batch`` per server, all in flight at once, and every op carries
    its session's sequence number, so a batch that timed out is sent again (within
    ``timeout``) and applied once (:mod:`excavator_gym.transport.engine`). A server that still does not answer raises
    :class:`~excavator_gym.errors.RequestTimeout` naming it, within ``timeout``; the
    other servers' results of that step are kept, so their sessions stay consistent. From
    then on the server is in ``servers_down`` and the step skips it: its
    sub-environments report reward 0 and ``truncated`` with ``infos["server_unavailable"]``
    set, while the others keep stepping. ``reset()`` tries it again (and raises while it is
    still down). A failed ``reset`` closes the sessions it created, so none is left behind.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": ["rgb_array"], "render_fps": 100}

    def __init__(
        self,
        num_envs: int,
        endpoint: str | Sequence[str] | None = None,
        config: str | None = None,
        server_id: str | Sequence[str] | None = None,
        mode: str = "residual",
        scenario: sc.Scenario | Sequence[sc.Scenario] | None = None,
        timeout: float = DEFAULT_TIMEOUT_S,
        render_mode: str | None = None,
        max_episode_steps: int | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        normalize: bool = False,
        last_action: bool = False,
        batch_size: int | None = None,
    ):
        check_mode(mode)
        autoreset_mode = AutoresetMode(autoreset_mode)
        if autoreset_mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ValueError(f"autoreset_mode must be NEXT_STEP or SAME_STEP, got {autoreset_mode}")
        self.metadata = {**self.metadata, "autoreset_mode": autoreset_mode}
        if max_episode_steps is not None and int(max_episode_steps) < 1:
            raise ValueError(f"max_episode_steps must be >= 1 or None, got {max_episode_steps}")
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        if int(num_envs) < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self.num_envs = int(num_envs)
        self.batch_size = self.num_envs if batch_size is None else int(batch_size)
        if not 1 <= self.batch_size <= self.num_envs:
            raise ValueError(f"batch_size must be in [1, num_envs = {self.num_envs}] or None, got {batch_size}")
        self.mode = mode
        if isinstance(scenario, (list, tuple)):
            if len(scenario) != self.num_envs:
                raise ValueError(f"{len(scenario)} scenarios for {self.num_envs} envs")
            self.scenarios = list(scenario)
        else:
            self.scenarios = [scenario] * self.num_envs
        self._conn = Connection(endpoint, config, timeout)
        try:
            ids = [server_id] if isinstance(server_id, str) else server_id
            self.servers: list[Server] = self._conn.servers(ids)
        except BaseException:
            self._conn.close()
            raise
        first = self.servers[0]
        for s in self.servers[1:]:
            if s.spec.observation != first.spec.observation or s.spec.action != first.spec.action:
                raise ValueError(f"servers {first.server_id} and {s.server_id} declare different spaces")
        self._obs_map = ObservationMap(first.spec, mode, normalize, last_action)
        self.observation_names = self._obs_map.names
        self.observation_layout = self._obs_map.layout
        self.single_observation_space = self._obs_map.space
        self.single_action_space = action_space(first.spec)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        # Sub-environment i lives on server i % S.
        self._server_of = [i % len(self.servers) for i in range(self.num_envs)]
        # The sessions, their sequence numbers, retries and batches in flight: one slot of
        # the transport's engine per sub-environment (``_sessions`` is its list, read only).
        self._engine = Engine(self._conn, self.servers, self._server_of, self.num_envs, len(first.spec.observation))
        self._sessions: list[bytes | None] = self._engine.sessions
        self._all_ids = np.arange(self.num_envs, dtype=np.intp)
        # Each sub-environment's last action sent; the ids the last recv() returned; the
        # resets of async_reset() not yet received, {i: (seed, scenario_json)}.
        self._sent_a = np.zeros((self.num_envs, 3))
        self._last_ids: np.ndarray | None = None
        self._resetting: dict[int, tuple[int, str]] = {}
        self._ready = False
        self._needs_reset = np.zeros(self.num_envs, dtype=bool)
        self._elapsed = np.zeros(self.num_envs, dtype=np.int64)
        self._obs = np.zeros((self.num_envs, len(first.spec.observation)), dtype=np.float32)
        # The previous step's actions (zero after a reset), for ``last_action``.
        self._last_a = np.zeros((self.num_envs, 3))
        # What render() draws: each sub-environment's task, pins and tip trace.
        self._tasks: list[dict | None] = [None] * self.num_envs
        self._pins = np.zeros((self.num_envs, 6))
        self._traces: list[list[tuple[float, float]]] = [[] for _ in range(self.num_envs)]
        self.servers_down: set[str] = set()
        self._closed = False

    # -- helpers ---------------------------------------------------------------------------

    #: Creates in flight at once, at most: fewer where a server's spec asks for it (see
    #: :meth:`creates_in_flight`). A create refused as ``Unavailable`` (queue full, e.g. by
    #: another client) is sent again after a pause, until the connection's timeout.
    CREATES_IN_FLIGHT = 32

    def creates_in_flight(self) -> int:
        """How many creates this vector env keeps in flight: :data:`CREATES_IN_FLIGHT`, and
        at most half of every server's ``max_in_flight_per_client`` and ``heavy_queue``
        (its spec), at least one. Half, so that the creates stay below the server's
        per-client cap with room for this client's other requests (a close, or a request
        that timed out and still holds its place on the server) and never fill the heavy
        queue by themselves."""
        caps = [min(s.spec.max_in_flight_per_client, s.spec.heavy_queue) // 2 for s in self.servers]
        return max(1, min([self.CREATES_IN_FLIGHT, *caps]))

    def _create_missing(self, seeds, texts, ids=None) -> dict[int, tuple[np.ndarray, dict]]:
        """Creates the sessions that do not exist yet (of sub-environments ``ids``, default
        all; ``seeds[i]`` and ``texts[i]`` theirs), up to :meth:`creates_in_flight` requests
        in flight together (the engine's :meth:`~excavator_gym.transport.engine.Engine.create`:
        a create that fails closes every session the call created), and returns
        ``{i: (obs, task)}`` of those created."""
        missing = [i for i in (range(self.num_envs) if ids is None else ids) if self._sessions[i] is None]
        for i in missing:
            # Try it again: a reset is the way back for a server that was down.
            self.servers_down.discard(self.servers[self._server_of[i]].server_id)
        made = self._engine.create(missing, seeds, texts, WIRE_MODE[self.mode], self.creates_in_flight())
        created = {}
        for i, (obs, task) in made.items():
            self._obs[i] = to_obs(obs)
            self._started(i, task)
            created[i] = (self._obs[i].copy(), task)
        return created

    def _raise_failed(self, failed) -> None:
        """Marks the servers that timed out as down and raises for the first."""
        for server, _, _ in failed:
            self.servers_down.add(server.server_id)
        if failed:
            _, group, e = failed[0]
            raise RequestTimeout(
                f"server `{e.server_id}` ({e.key}) did not answer within {e.timeout_s:g} s; its sub-environments {group} are skipped until reset(); the other servers' sub-environments stepped",
                e.server_id, e.key, e.timeout_s,
            )

    # -- VectorEnv API ------------------------------------------------------------------------

    def _reset_plan(self, seed, options) -> tuple[list[int], list[str]]:
        """Seeds the generator and returns each sub-environment's episode seed and scenario
        text for a reset (see :meth:`reset`)."""
        # The vector env's own generator (for later automatic resets) is seeded by the
        # first seed.
        super().reset(seed=None if seed is None else int(seed if isinstance(seed, (int, np.integer)) else list(seed)[0]))
        if seed is None:
            seeds = [int(x) for x in self.np_random.integers(0, 2**63 - 1, size=self.num_envs)]
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = [int(x) for x in seed]
            if len(seeds) != self.num_envs:
                raise ValueError(f"{len(seeds)} seeds for {self.num_envs} envs")
        options = dict(options or {})
        if "scenario" in options:
            s = options.pop("scenario")
            self.scenarios = list(s) if isinstance(s, (list, tuple)) else [s] * self.num_envs
        # Other options: fields over each scenario for this reset (and the automatic resets
        # after it, which keep a session's scenario), merged by the server (``"preset"``).
        texts = [sc.to_json(sc.with_overrides(s, options) if options else s) for s in self.scenarios]
        return seeds, texts

    def _begin_episodes(self) -> None:
        self._ready = True
        self._needs_reset[:] = False
        self._elapsed[:] = 0
        self._last_a[:] = 0.0
        self._last_ids = None
        self._resetting = {}

    def reset(self, *, seed: int | Sequence[int] | None = None, options: dict | None = None):
        # Requests still in flight from send() are read first (their results dropped).
        self._engine.drain()
        seeds, texts = self._reset_plan(seed, options)
        existing = [i for i in range(self.num_envs) if self._sessions[i] is not None]
        if existing:
            r, failed = self._engine.resets({i: (seeds[i], texts[i]) for i in existing})
            self._raise_failed(failed)
            for k, i in enumerate(existing):
                if k in r.resets:
                    self._obs[i] = to_obs(r.resets[k][0])
                    self._started(i, r.resets[k][1])
                    self.servers_down.discard(self.servers[self._server_of[i]].server_id)
                elif isinstance(r.errors.get(k), UnknownSession):
                    self._engine.forget(i)  # reclaimed, or the server restarted
                    self._ready = False
                else:
                    raise r.errors[k]
        self._create_missing(seeds, texts)
        self._begin_episodes()
        return self._obs_map(self._obs, self._last_a), {}

    def async_reset(self, *, seed: int | Sequence[int] | None = None, options: dict | None = None) -> None:
        """Sends the reset of every sub-environment without waiting (``seed`` and
        ``options`` as :meth:`reset`'s); :meth:`recv` returns them, ``batch_size`` at a
        time, with reward 0 and neither terminated nor truncated. The resets go as one
        ``Batch`` per server and group of ``batch_size`` sub-environments. Sessions that do
        not exist yet (the first reset) are created here, waited for (a create is not a
        ``Batch`` op), and are ready at once. Requests still in flight are read first
        (their results dropped)."""
        self._engine.drain()
        seeds, texts = self._reset_plan(seed, options)
        existing = [i for i in range(self.num_envs) if self._sessions[i] is not None]
        created = self._create_missing(seeds, texts)
        self._begin_episodes()
        self._resetting = {i: (seeds[i], texts[i]) for i in existing}
        self._engine.mark_reset(created)
        b = self.batch_size
        for start in range(0, len(existing), b):
            chunk = existing[start:start + b]
            self._engine.launch(chunk, {i: self._resetting[i] for i in chunk}, None)

    def send(self, actions, env_ids=None) -> None:
        """Sends the actions of sub-environments ``env_ids`` (``actions[k]`` is
        ``env_ids[k]``'s; default: the ids the last :meth:`recv` returned) without waiting:
        one ``Batch`` request per server. Autoreset as :meth:`step`: a sub-environment whose
        episode ended is reset instead (its action ignored). Everything is checked before
        anything is sent: ``actions`` of another shape than ``(len(env_ids), 3)`` raise
        :class:`~excavator_gym.errors.InvalidAction`, values out of the space its
        subclasses, bad ids :class:`~excavator_gym.errors.InvalidEnvIds`, and a
        sub-environment sent and not yet returned by :meth:`recv`
        :class:`~excavator_gym.errors.AlreadyInFlight`."""
        if not self._ready:
            raise gym.error.ResetNeeded("call reset() or async_reset() before send()")
        ids = self._env_ids(env_ids)
        try:
            a = np.asarray(actions, dtype=np.float64)
        except (TypeError, ValueError) as e:
            raise InvalidAction(f"actions must be numbers of shape ({len(ids)}, 3), got {actions!r}: {e}") from None
        if a.shape != (len(ids), 3):
            raise InvalidAction(f"actions must have shape ({len(ids)}, 3) for {len(ids)} env_ids, got shape {a.shape}")
        self._check_idle(ids)
        full = np.zeros((self.num_envs, 3))
        full[ids] = a
        live = np.zeros(self.num_envs, dtype=bool)
        live[ids] = True
        full = check_action(full, self.action_space, live=live & ~self._needs_reset)
        self._launch_step(ids, full)

    def recv(self):
        """The results of ``batch_size`` sub-environments sent and answered, whichever
        answered first (waiting for them): ``(obs, rewards, terminated, truncated, infos)``
        with one row each, in the order of ``infos["env_id"]`` (their ids, ascending); the
        infos keys are :meth:`step`'s. Raises :class:`~excavator_gym.errors.NothingInFlight`
        when fewer than ``batch_size`` are sent and not yet received. Errors are raised as
        :meth:`step` raises them, after the other rows' results are kept; the next
        :meth:`send` without ``env_ids`` is for this call's sub-environments."""
        b = self._engine
        if b.n_in_flight + b.n_ready < self.batch_size:
            raise NothingInFlight(
                f"recv() returns {self.batch_size} sub-environments (batch_size) and {b.n_in_flight + b.n_ready} are sent and not yet received: send() first"
            )
        b.wait(lambda: b.n_ready < self.batch_size)
        idx = b.take_ready(self.batch_size)
        self._last_ids = idx
        obs, rewards, terminated, truncated, infos = self._finish(idx)
        infos["env_id"] = idx.copy()
        return obs, rewards, terminated, truncated, infos

    def step(self, actions):
        if not self._ready:
            raise gym.error.ResetNeeded("call reset() before step()")
        self._check_idle(self._all_ids)
        # Checked for the whole batch before anything is sent, so a bad row changes no
        # sub-environment (the server would refuse just that row and step the others).
        a = check_action(actions, self.action_space, live=~self._needs_reset)
        # A send of every sub-environment and a recv of all of them.
        self._launch_step(self._all_ids, a)
        b = self._engine
        b.wait(lambda: b.n_ready < self.num_envs)
        return self._finish(b.take_ready(self.num_envs))

    def _env_ids(self, env_ids) -> np.ndarray:
        if env_ids is None:
            if self._last_ids is None:
                raise InvalidEnvIds("send() without env_ids sends to the sub-environments the last recv() returned, and there was none since the reset")
            return self._last_ids
        try:
            ids = np.asarray(env_ids)
        except (TypeError, ValueError) as e:
            raise InvalidEnvIds(f"env_ids must be integers, got {env_ids!r}: {e}") from None
        if ids.ndim == 0:
            ids = ids[None]
        if ids.ndim != 1 or not (ids.size == 0 or np.issubdtype(ids.dtype, np.integer)):
            raise InvalidEnvIds(f"env_ids must be a sequence of integers, got {env_ids!r}")
        ids = ids.astype(np.intp)
        if ids.size == 0:
            raise InvalidEnvIds("env_ids is empty")
        if ids.min() < 0 or ids.max() >= self.num_envs:
            raise InvalidEnvIds(f"env_ids must lie in [0, {self.num_envs}), got {ids.tolist()}")
        if np.unique(ids).size != ids.size:
            raise InvalidEnvIds(f"env_ids repeat a sub-environment: {ids.tolist()}")
        return ids

    def _check_idle(self, ids: np.ndarray) -> None:
        busy = ids[self._engine.state[ids] != IDLE]
        if busy.size:
            raise AlreadyInFlight(
                f"sub-environments {busy.tolist()} were sent and not yet returned by recv(): recv() them first", busy.tolist()
            )

    def _launch_step(self, ids: np.ndarray, a: np.ndarray) -> None:
        """Sends ``a[ids]`` (``a`` is ``(num_envs, 3)``, checked), resetting those of
        ``ids`` whose episode ended (their seeds drawn from the generator in id order)."""
        resets = {}
        need = ids[self._needs_reset[ids]]
        if need.size:
            need = np.sort(need)
            draws = self.np_random.integers(0, 2**63 - 1, size=int(need.size))
            for k, i in enumerate(need):
                resets[int(i)] = (int(draws[k]), None)
        self._sent_a[ids] = a[ids]
        self._engine.launch(ids, resets, a, down=self.servers_down)

    def _recreate_lost(self, idx: np.ndarray, r: BatchReply) -> None:
        """The rows of :meth:`async_reset`'s resets: done; one whose session is gone
        (``UnknownSession``: reclaimed, or the server restarted) is created again, waited
        for, and becomes a reset."""
        lost = {}
        for k, i in enumerate(idx.tolist()):
            plan = self._resetting.pop(i, None)
            if plan is None:
                continue
            if k in r.resets:
                self.servers_down.discard(self.servers[self._server_of[i]].server_id)
            elif isinstance(r.errors.get(k), UnknownSession) and i not in self._engine.whole:
                self._engine.forget(i)
                lost[k] = (i, plan)
        if lost:
            made = self._create_missing({i: p[0] for i, p in lost.values()}, {i: p[1] for i, p in lost.values()}, ids=[i for i, _ in lost.values()])
            for k, (i, _) in lost.items():
                del r.errors[k]
                r.kind[k] = WAS_RESET
                r.resets[k] = made[i]

    def _finish(self, idx: np.ndarray):
        """``step``'s results for sub-environments ``idx`` (sorted; answered, taken from the
        ready queue): their rows of ``(obs, rewards, terminated, truncated, infos)``, the
        client's state of them updated, then errors raised."""
        r = self._engine.take(idx)
        if self._resetting:
            self._recreate_lost(idx, r)
        n = len(idx)
        # Every sub-environment (step): the state's rows as views, else copies written back.
        sel = slice(None) if n == self.num_envs else idx
        failed = self._engine.failures(idx)
        down = self._engine.skipped[sel].copy()
        if failed:
            pos = {int(i): k for k, i in enumerate(idx)}
            for _, group, _ in failed:
                for i in group:
                    if i in pos:
                        down[pos[i]] = True
        whole = [k for k, i in enumerate(idx.tolist()) if i in self._engine.whole] if self._engine.whole else []
        a = self._sent_a[sel]
        stepped = r.kind == STEPPED
        was_reset = r.kind == WAS_RESET
        obs = np.where(stepped[:, None], r.obs, self._obs[sel])
        for k, (o, task) in r.resets.items():
            obs[k] = o
            self._started(int(idx[k]), task)
        last_a = self._last_a[sel]
        last_a[stepped] = a[stepped]
        last_a[was_reset] = 0.0
        self._last_a[sel] = last_a
        if self.render_mode is not None:
            for k in np.flatnonzero(stepped):
                i = idx[k]
                self._pins[i] = r.pins_m[k]
                self._traces[i].append((float(r.pins_m[k][4]), float(r.pins_m[k][5])))
        terminated = r.terminated & stepped
        elapsed = self._elapsed[sel]
        elapsed[stepped] += 1
        elapsed[was_reset] = 0
        self._elapsed[sel] = elapsed
        truncated = r.truncated & stepped
        if self.max_episode_steps is not None:
            truncated |= stepped & ~terminated & (elapsed >= self.max_episode_steps)
        rewards = np.where(stepped, r.reward, 0.0)
        ok = r.kind != FAILED
        self._obs[idx[ok]] = to_obs(obs[ok])
        ended = (terminated | truncated) & ok
        final_obs = None
        if self.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP and ended.any() and not r.errors and not failed:
            final_obs = np.empty(n, dtype=object)
            for k in np.flatnonzero(ended):
                final_obs[k] = self._obs_map(self._obs[idx[k]], self._last_a[idx[k]])
            draws = self.np_random.integers(0, 2**63 - 1, size=int(ended.sum()))
            ends = [int(idx[k]) for k in np.flatnonzero(ended)]
            rr, rfailed = self._engine.resets({i: (int(draws[j]), None) for j, i in enumerate(ends)})
            for j, i in enumerate(ends):
                if j in rr.resets:
                    self._obs[i] = to_obs(rr.resets[j][0])
                    self._elapsed[i] = 0
                    self._last_a[i] = 0.0
                    self._started(i, rr.resets[j][1])
                else:
                    self._needs_reset[i] = True  # retried by the next step
            self._raise_failed(rfailed)
            if rr.errors:
                j = min(rr.errors)
                raise type(rr.errors[j])(f"sub-environment {ends[j]} (reset): {rr.errors[j].message}")
        else:
            self._needs_reset[idx[ok]] = ended[ok]
        self._raise_failed(failed)
        # Sub-environments of a server that is down: truncated, reward 0, obs unchanged.
        truncated = truncated | down
        errors = {k: e for k, e in r.errors.items() if not down[k]}
        if errors:
            # The other sub-environments stepped or reset and stay consistent; the failed
            # ones changed nothing on the server.
            k = min(errors)
            e = errors[k]
            if k in whole:
                raise e  # the server refused the whole request (or its reply was no reply)
            raise type(e)(f"sub-environment {idx[k]}: {e.message}")
        infos = {
            "time_s": r.time_s, "_time_s": stepped,
            "vertical_error_m": r.vertical_error_m, "_vertical_error_m": stepped,
            "joint_error_rad": r.joint_error_rad, "_joint_error_rad": stepped,
            "command": r.command, "_command": stepped,
            "reward_terms": r.reward_terms, "_reward_terms": stepped,
        }
        for f in SOIL_FIELDS:
            infos[f], infos["_" + f] = getattr(r, f), stepped
        if r.surface_ahead:
            rows = np.array([k in r.surface_ahead for k in range(n)])
            dim = len(next(iter(r.surface_ahead.values())))
            infos["surface_ahead"] = np.array([r.surface_ahead.get(k, np.zeros(dim)) for k in range(n)])
            infos["_surface_ahead"] = rows
        if down.any():
            infos["server_unavailable"] = down.copy()
            infos["_server_unavailable"] = down.copy()
        if final_obs is not None:
            infos["final_obs"], infos["_final_obs"] = final_obs, ended
        if r.termination:
            infos["termination"] = np.array([r.termination.get(k, "") for k in range(n)], dtype=object)
            infos["_termination"] = stepped
        return self._obs_map(self._obs[sel], self._last_a[sel]), rewards, terminated, truncated, infos

    def _started(self, i: int, task: dict) -> None:
        """Sub-environment ``i`` began an episode of ``task``: what render() draws."""
        if self.render_mode is None:
            return
        self._tasks[i] = task
        self._pins[i] = task["pins_m"]
        self._traces[i] = [tuple(self._pins[i][4:6])]

    def render(self) -> tuple[np.ndarray, ...] | None:
        """One RGB frame per sub-environment (``render_mode="rgb_array"``), else ``None``."""
        if self.render_mode != "rgb_array":
            return None
        if not self._ready:
            raise gym.error.ResetNeeded("call reset() before render()")
        return tuple(draw(t, p, tr) for t, p, tr in zip(self._tasks, self._pins, self._traces))

    def close_extras(self, **kwargs):
        """Closes every session and the zenoh session (idempotent; nothing for an env whose
        constructor raised, which Gymnasium's ``__del__`` closes too)."""
        if getattr(self, "_closed", True):
            return
        self._closed = True
        self._engine.close(skip=self.servers_down)
        self._ready = False
        self._conn.close()
