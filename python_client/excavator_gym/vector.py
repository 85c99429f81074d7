"""Many sessions stepped together: one batched request per server per step."""

from __future__ import annotations

import time
from typing import Sequence

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import scenarios as sc
from .errors import QuotaExceeded, RequestTimeout, SequenceMismatch, Unavailable, UnknownSession
from .render import draw
from .spaces import WIRE_MODE, ObservationMap, action_space, check_action, check_mode, to_obs
from .transport.client import DEFAULT_TIMEOUT_S, Connection, Server
from .transport.fast import FAILED, SOIL_FIELDS, STEPPED, WAS_RESET, BatchReply, decode_batch, encode_batch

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

    ``reset(seed=..., options=...)``: as :class:`~excavator_gym.env.ExcavatorEnv`'s
    (``options={"scenario": ...}`` replaces the scenarios, one or a list; other keys are
    fields merged over each scenario for that reset and its sub-environments' automatic
    resets). ``reset(seed=s)`` gives sub-environment ``i`` the episode seed ``s + i`` (or ``s[i]``
    for a list); later automatic resets draw their seeds from the vector env's generator.
    ``infos`` holds ``time_s``, ``vertical_error_m``, ``joint_error_rad``, ``command`` and
    ``reward_terms`` (``(N, 3)``: the costs of :data:`~excavator_gym.env.REWARD_TERMS`),
    each with its ``_name`` mask of the sub-environments that stepped.

    ## Several servers, and one of them failing

    Each step sends one ``Batch`` per server, all in flight at once, and every op carries
    its session's sequence number, so a batch that timed out is sent again (within
    ``timeout``) and applied once. A server that still does not answer raises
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
        self._groups = [[i for i in range(self.num_envs) if self._server_of[i] == s] for s in range(len(self.servers))]
        self._sessions: list[bytes | None] = [None] * self.num_envs
        self._group_sessions: list[list[bytes]] = []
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

    def _batch(self, resets: dict[int, tuple[int | None, str | None]], actions: np.ndarray | None) -> tuple[BatchReply, list[tuple[Server, list[int], RequestTimeout]]]:
        """Sends one Batch request per live server (all in flight at once); the results are
        gathered into one :class:`BatchReply` indexed by sub-environment (a skipped or
        failed server's rows are errors). With ``actions`` every sub-environment steps or
        resets; without, only those in ``resets`` reset. Returns the reply and the servers
        that timed out, with their sub-environments."""
        d = self._obs.shape[1]
        jobs = []
        for s, group in enumerate(self._groups):
            server = self.servers[s]
            if server.server_id in self.servers_down and actions is not None:
                continue
            if actions is None:
                group = [i for i in group if i in resets]
            if group:
                jobs.append((server, group))
        out = BatchReply.empty(self.num_envs, d)
        out.kind[:] = FAILED
        failed = []
        per_try = self._conn.timeout / (self._conn.retries + 1)

        def send(server: Server, group: list[int], seqs: list[int]):
            sess = [self._sessions[i] for i in group]
            acts = np.zeros((len(group), 3)) if actions is None else actions[group]
            local = {k: resets[i] for k, i in enumerate(group) if i in resets} if resets else None
            rid = self._conn.next_id()
            return rid, server.send(encode_batch(rid, sess, seqs, acts, local), per_try)

        def seqs_of(server: Server, group: list[int], ahead: bool) -> list[int]:
            return [server.seq[self._sessions[i]] + (1 if ahead and self._sessions[i] in server.uncertain else 0) for i in group]

        # Sessions left uncertain by an earlier timeout are sent as if the lost op had been
        # applied; a SequenceMismatch row says it was not, and that row is sent again with
        # the old number in the retry round.
        todo = [(server, group, seqs_of(server, group, True)) for server, group in jobs]
        for attempt in range(self._conn.retries + 1):
            pending = [(server, group, seqs, send(server, group, seqs)) for server, group, seqs in todo]
            todo = []
            for server, group, seqs, (rid, handle) in pending:
                try:
                    r = decode_batch(server.receive(handle, per_try), rid, len(group), d)
                except RequestTimeout as e:
                    if attempt == self._conn.retries:
                        for i in group:
                            server.uncertain.add(self._sessions[i])
                        failed.append((server, group, e))
                    else:
                        todo.append((server, group, seqs))
                    continue
                if not r.errors and not server.uncertain:
                    # The common case, every row applied: the rows are copied as arrays
                    # (a Python loop over the rows was a third of a large batch's time).
                    for k, i in enumerate(group):
                        server.seq[self._sessions[i]] = seqs[k] + 1
                    self._take_rows(out, r, group)
                    continue
                retry_rows = []
                for k, i in enumerate(group):
                    sid = self._sessions[i]
                    err = r.errors.get(k)
                    if isinstance(err, SequenceMismatch) and sid in server.uncertain and seqs[k] == server.seq[sid] + 1:
                        server.uncertain.discard(sid)
                        retry_rows.append(k)
                        continue
                    if err is None or (sid in server.uncertain and not isinstance(err, SequenceMismatch)):
                        # Applied (or refused after passing the sequence check).
                        server.seq[sid] = seqs[k] + (1 if err is None else 0)
                        server.uncertain.discard(sid)
                    self._take(out, r, k, i)
                if retry_rows:
                    g = [group[k] for k in retry_rows]
                    todo.append((server, g, seqs_of(server, g, False)))
            if not todo:
                break
        return out, failed

    _ROW_FIELDS = ("kind",) + BatchReply.ROW_FIELDS

    @classmethod
    def _take_rows(cls, out: BatchReply, r: BatchReply, group: list[int]) -> None:
        """Every row of ``r`` into rows ``group`` of ``out`` (``r`` has no errors)."""
        idx = np.asarray(group, dtype=np.intp)
        for name in cls._ROW_FIELDS:
            getattr(out, name)[idx] = getattr(r, name)
        for name in ("termination", "resets", "surface_ahead"):
            src = getattr(r, name)
            if src:
                dst = getattr(out, name)
                for k, v in src.items():
                    dst[group[k]] = v

    @staticmethod
    def _take(out: BatchReply, r: BatchReply, k: int, i: int) -> None:
        """Row ``k`` of ``r`` into row ``i`` of ``out``."""
        for name in ExcavatorVectorEnv._ROW_FIELDS:
            getattr(out, name)[i] = getattr(r, name)[k]
        for name in ("termination", "errors", "resets", "surface_ahead"):
            src = getattr(r, name)
            if k in src:
                getattr(out, name)[i] = src[k]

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

    def _check_session_quota(self, todo: list[tuple[int, Server]]) -> None:
        """Raises :class:`~excavator_gym.errors.QuotaExceeded` before anything is created
        when a server would hold more of this env's sessions than its spec's
        ``max_sessions_per_client``."""
        for server in {id(s): s for _, s in todo}.values():
            held = sum(1 for i in range(self.num_envs) if self._sessions[i] is not None and self.servers[self._server_of[i]] is server)
            want = held + sum(1 for _, s in todo if s is server)
            cap = server.spec.max_sessions_per_client
            if want > cap:
                raise QuotaExceeded(
                    f"server `{server.server_id}` lets one client hold at most {cap} sessions (max_sessions_per_client); "
                    f"this vector env needs {want} there: use fewer sub-environments per server, or more servers"
                )

    def _create_missing(self, seeds: list[int], texts: list[str]) -> None:
        """Creates the sessions that do not exist yet (up to :meth:`creates_in_flight`
        requests in flight together). If any create fails, every session this call created
        is closed (also those whose reply came after the failure) and the first error is
        raised. ``QuotaExceeded`` is never retried: it is raised with the server's limits
        (checked against the spec before anything is sent, where it can be)."""
        todo = []
        for i in range(self.num_envs):
            if self._sessions[i] is None:
                server = self.servers[self._server_of[i]]
                if server.server_id in self.servers_down:
                    # Try it again: a reset is the way back for a server that was down.
                    self.servers_down.discard(server.server_id)
                todo.append((i, server))
        self._check_session_quota(todo)
        wave_size = self.creates_in_flight()
        made, first_error = [], None
        deadline = time.monotonic() + self._conn.timeout
        while todo and first_error is None:
            wave, todo = todo[:wave_size], todo[wave_size:]
            pending = [(i, server, server.start_request(Server.create_body(texts[i], WIRE_MODE[self.mode], seeds[i]))) for i, server in wave]
            busy = []
            for i, server, started in pending:
                try:
                    sid, obs, task = server.created(server.finish_request(started))
                except Unavailable as e:  # queue full: nothing was created; send it again
                    if time.monotonic() < deadline:
                        busy.append((i, server))
                    elif first_error is None:
                        first_error = e
                    continue
                except QuotaExceeded as e:  # a limit of this client's: not retried
                    if first_error is None:
                        sp = server.spec
                        first_error = QuotaExceeded(
                            f"{e.message} (server `{server.server_id}`: max_sessions_per_client {sp.max_sessions_per_client}, "
                            f"max_in_flight_per_client {sp.max_in_flight_per_client}; this vector env keeps {wave_size} creates in flight)"
                        )
                    continue
                except Exception as e:  # every in-flight create is read before raising
                    if first_error is None:
                        first_error = e
                    continue
                made.append((i, server, sid, obs, task))
            if busy:
                time.sleep(0.05)
                todo = busy + todo
        if first_error is not None:
            for _, server, sid, _, _ in made:
                try:
                    server.close_session(sid)
                except Exception:
                    pass
            raise first_error
        for i, _, sid, obs, task in made:
            self._sessions[i] = sid
            self._obs[i] = to_obs(obs)
            self._started(i, task)

    def _raise_failed(self, failed) -> None:
        """Marks the servers that timed out as down and raises for the first."""
        for server, _, _ in failed:
            self.servers_down.add(server.server_id)
        if failed:
            server, group, e = failed[0]
            raise RequestTimeout(
                f"server `{server.server_id}` ({server.key}) did not answer within {self._conn.timeout:g} s; its sub-environments {group} are skipped until reset(); the other servers' sub-environments stepped",
                server.server_id, server.key, self._conn.timeout,
            )

    # -- VectorEnv API ------------------------------------------------------------------------

    def reset(self, *, seed: int | Sequence[int] | None = None, options: dict | None = None):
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
        existing = {i: (seeds[i], texts[i]) for i in range(self.num_envs) if self._sessions[i] is not None}
        if existing:
            r, failed = self._batch(existing, None)
            self._raise_failed(failed)
            for i in existing:
                if i in r.resets:
                    self._obs[i] = to_obs(r.resets[i][0])
                    self._started(i, r.resets[i][1])
                    self.servers_down.discard(self.servers[self._server_of[i]].server_id)
                elif isinstance(r.errors.get(i), UnknownSession):
                    self._sessions[i] = None  # reclaimed, or the server restarted
                    self._ready = False
                else:
                    raise r.errors[i]
        self._create_missing(seeds, texts)
        self._group_sessions = [[self._sessions[i] for i in g] for g in self._groups]
        self._ready = True
        self._needs_reset[:] = False
        self._elapsed[:] = 0
        self._last_a[:] = 0.0
        return self._obs_map(self._obs, self._last_a), {}

    def step(self, actions):
        if not self._ready:
            raise gym.error.ResetNeeded("call reset() before step()")
        # Checked for the whole batch before anything is sent, so a bad row changes no
        # sub-environment (the server would refuse just that row and step the others).
        a = check_action(actions, self.action_space, live=~self._needs_reset)
        resets = {}
        if self._needs_reset.any():
            draws = self.np_random.integers(0, 2**63 - 1, size=int(self._needs_reset.sum()))
            for k, i in enumerate(np.flatnonzero(self._needs_reset)):
                resets[int(i)] = (int(draws[k]), None)
        r, failed = self._batch(resets, a)
        down = np.array([self.servers[self._server_of[i]].server_id in self.servers_down for i in range(self.num_envs)])
        for _, group, _ in failed:
            down[group] = True
        stepped = r.kind == STEPPED
        obs = np.where(stepped[:, None], r.obs, self._obs)
        for i, (o, task) in r.resets.items():
            obs[i] = o
            self._started(i, task)
        self._last_a[stepped] = a[stepped]
        self._last_a[r.kind == WAS_RESET] = 0.0
        if self.render_mode is not None:
            for i in np.flatnonzero(stepped):
                self._pins[i] = r.pins_m[i]
                self._traces[i].append((float(r.pins_m[i][4]), float(r.pins_m[i][5])))
        terminated = r.terminated & stepped
        self._elapsed[stepped] += 1
        self._elapsed[r.kind == WAS_RESET] = 0
        truncated = r.truncated & stepped
        if self.max_episode_steps is not None:
            truncated |= stepped & ~terminated & (self._elapsed >= self.max_episode_steps)
        rewards = np.where(stepped, r.reward, 0.0)
        ok = r.kind != FAILED
        self._obs[ok] = to_obs(obs[ok])
        ended = (terminated | truncated) & ok
        final_obs = None
        if self.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP and ended.any() and not r.errors and not failed:
            final_obs = np.empty(self.num_envs, dtype=object)
            for i in np.flatnonzero(ended):
                final_obs[i] = self._obs_map(self._obs[i], self._last_a[i])
            draws = self.np_random.integers(0, 2**63 - 1, size=int(ended.sum()))
            rr, rfailed = self._batch({int(i): (int(draws[k]), None) for k, i in enumerate(np.flatnonzero(ended))}, None)
            for i in np.flatnonzero(ended):
                i = int(i)
                if i in rr.resets:
                    self._obs[i] = to_obs(rr.resets[i][0])
                    self._elapsed[i] = 0
                    self._last_a[i] = 0.0
                    self._started(i, rr.resets[i][1])
                else:
                    self._needs_reset[i] = True  # retried by the next step
            self._raise_failed(rfailed)
            if rr.errors:
                i = min(rr.errors)
                raise type(rr.errors[i])(f"sub-environment {i} (reset): {rr.errors[i].message}")
        else:
            self._needs_reset[ok] = ended[ok]
        self._raise_failed(failed)
        # Sub-environments of a server that is down: truncated, reward 0, obs unchanged.
        truncated = truncated | down
        r.errors = {i: e for i, e in r.errors.items() if not down[i]}
        if r.errors:
            # The other sub-environments stepped or reset and stay consistent; the failed
            # ones changed nothing on the server.
            i = min(r.errors)
            e = r.errors[i]
            raise type(e)(f"sub-environment {i}: {e.message}")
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
            rows = np.array([i in r.surface_ahead for i in range(self.num_envs)])
            dim = len(next(iter(r.surface_ahead.values())))
            infos["surface_ahead"] = np.array([r.surface_ahead.get(i, np.zeros(dim)) for i in range(self.num_envs)])
            infos["_surface_ahead"] = rows
        if down.any():
            infos["server_unavailable"] = down.copy()
            infos["_server_unavailable"] = down.copy()
        if final_obs is not None:
            infos["final_obs"], infos["_final_obs"] = final_obs, ended
        if r.termination:
            infos["termination"] = np.array([r.termination.get(i, "") for i in range(self.num_envs)], dtype=object)
            infos["_termination"] = stepped
        return self._obs_map(self._obs, self._last_a), rewards, terminated, truncated, infos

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
        """Closes every session and the zenoh session (idempotent)."""
        if self._closed:
            return
        self._closed = True
        for i, sid in enumerate(self._sessions):
            if sid is not None and self.servers[self._server_of[i]].server_id not in self.servers_down:
                try:
                    self.servers[self._server_of[i]].close_session(sid)
                except Exception:
                    pass
        self._sessions = [None] * self.num_envs
        self._ready = False
        self._conn.close()
