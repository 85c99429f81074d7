"""The straight-line scraping task as a Gymnasium environment, simulated by
``excavator serve`` and reached over zenoh."""

from __future__ import annotations

from typing import Sequence

import gymnasium as gym
import numpy as np

from . import scenarios as sc
from .errors import UnknownSession
from .render import draw
from .spaces import REWARD_TERMS, WIRE_MODE, ObservationMap, action_space, check_action, check_mode
from .transport.client import DEFAULT_TIMEOUT_S, Connection
from .transport.engine import Engine
from .transport.fast import SOIL_FIELDS

__all__ = ["ExcavatorEnv", "REWARD_TERMS"]


class ExcavatorEnv(gym.Env):
    """Straight-line scraping with a 21-ton hydraulic excavator (Lee & Chang 2002).

    ## Description

    The bucket's tooth tip must follow a straight 4 m line on a surface of any incline in
    8 s (raised-cosine speed profile) with a constant bucket attack angle, in free space or
    scraping gravel. The plant is a full hydraulic model (boom, arm and bucket rigid bodies,
    cylinders, spool valves with a ~30 % overlap dead zone, two pumps, pilot stage, oil
    compressibility, reliefs, friction, end stops, soil contact, 100 Hz resolvers),
    simulated by ``excavator serve``; this class talks to it over zenoh.

    ## Action Space

    ``Box(-1, 1, (3,), float32)``: boom, arm, bucket.

    - ``mode="direct"``: the valve commands.
    - ``mode="residual"`` (default): a correction of what the TDCSA-ISS baseline, run on the
      server, tracks (a learned reference adjustment): ``action[0]`` moves the reference
      tooth tip along the task line's normal (+1 = 2 cm up, out of the surface),
      ``action[1]`` along the line (+1 = 2 cm ahead in the direction of motion),
      ``action[2]`` turns the bucket's attack angle (+1 = 0.5 deg counter-clockwise). The
      server's spec states these sizes (``self.spec_reply.residual``). A zero action is the
      baseline exactly; uniform random actions keep the tip within 3 cm RMS.

    ## Observation Space

    ``Box(low, high, (OBS_DIM,), float32)`` with the bounds of the server's spec
    (``self.spec_reply.observation`` names each element and its unit; ``OBS_DIM`` is its
    length, that of :data:`~excavator_gym.transport.observation_layout.OBSERVATION` for a
    default server), in physical units chosen so that typical values lie within about
    +/-10 (no running normalisation needed): joint angles (rad) and rates (rad/s), piston
    errors (cm), their integrals (cm s) and previews at 10, 50 and 100 ms (cm), reference
    piston velocities (m/s), pump and chamber pressures (10 MPa), the previous command, the
    motion's progress and the measured vertical tip error (cm).

    With ``last_action=True`` three more elements follow: the previous step's action
    (the residual, in residual mode; zero after a reset). With ``normalize=True`` each
    element is ``(x - centre) / scale`` with the scales of
    :data:`excavator_gym.spaces.NORMALIZATION` (a TDCSA-ISS episode then lies within about
    +/-3; the space's bounds are transformed alike). ``self.observation_names`` (also in
    the reset's ``info["observation_names"]``) and ``self.observation_layout`` (name, unit,
    low, high) name every element.

    ## Rewards

    Per step, in [0, 1]: ``1 - 0.9 g(vertical_error / 5 mm) - 0.05 mean_j g(joint_error_j
    / 1 deg) - 0.05 g(|u - u_prev| / 0.2)`` with ``g(x) = x^2 / (1 + x^2)`` (the
    ``tracking`` reward; the scenario's ``reward`` sets the weights and scales, and
    ``reward={"kind": "v0"}`` gives the first reward, 0.8 at 2 cm, 0.1 at 2 deg, 0.1 at
    0.1). ``info["reward_terms"]`` holds the three costs in the order of
    :data:`REWARD_TERMS` (also in the reset's ``info["reward_term_names"]``). The reward is
    positive, so terminating early loses the rest of the episode's reward.

    ## Starting State

    The front at the start of the line, at rest, with the pressures of holding it there.
    What a seed changes: the parameters drawn by the scenario's ``randomization`` (link
    masses, payload, bulk modulus, valve gains, friction) and the sensor noise
    (``angle_noise_rad``, ``pressure_noise_pa``). The presets (and the default scenario)
    have neither, so every seed gives the same episode there, as in the paper's
    experiments; ``excavator_gym.scenarios.TRAIN_SCENARIOS`` randomise.

    ## Episode End

    Terminated when the plant diverges, the tip is more than 1 m from its reference, or
    digs more than 0.3 m below the line. Truncated after the 8 s motion and 1 s settle
    (900 steps of 10 ms; ``gymnasium.make`` registers ``max_episode_steps=900``).

    ## Arguments

    - ``endpoint``: zenoh endpoint(s) of the server, default ``tcp/127.0.0.1:7447``.
    - ``config``: a zenoh JSON5 config file instead (routers, TLS, user/password).
    - ``server_id``: the server to use; default: the first one discovered through the
      servers' liveliness tokens.
    - ``mode``: ``"residual"`` (default) or ``"direct"``.
    - ``scenario``: a preset name (``free-0``, ``gravel-p30``, ...) or a dict of scenario
      fields, optionally with ``"preset"`` (see :mod:`excavator_gym.scenarios`).
    - ``timeout``: seconds to wait for the server, default 5.
    - ``render_mode``: ``None`` or ``"rgb_array"``.
    - ``normalize``: scale the observation by :data:`~excavator_gym.spaces.NORMALIZATION`
      (default ``False``: physical units).
    - ``last_action``: append the previous action to the observation (default ``False``).

    ``reset(seed=..., options=...)``: ``options={"scenario": ...}`` replaces the scenario;
    any other keys are scenario fields merged over the current one (by the server: the
    client sends ``{"preset": <current>, **options}``), e.g.
    ``options={"payload_kg": 500, "line": {"incline_deg": 10}}``, for that reset only.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 100}

    def __init__(
        self,
        endpoint: str | Sequence[str] | None = None,
        config: str | None = None,
        server_id: str | None = None,
        mode: str = "residual",
        scenario: sc.Scenario | None = None,
        timeout: float = DEFAULT_TIMEOUT_S,
        render_mode: str | None = None,
        normalize: bool = False,
        last_action: bool = False,
    ):
        check_mode(mode)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.mode = mode
        self.scenario = scenario
        self.render_mode = render_mode
        self._conn = Connection(endpoint, config, timeout)
        try:
            self.server = self._conn.server(server_id)
        except BaseException:
            self._conn.close()
            raise
        self.spec_reply = self.server.spec
        self._obs_map = ObservationMap(self.spec_reply, mode, normalize, last_action)
        self.observation_space = self._obs_map.space
        self.observation_layout = self._obs_map.layout
        self.observation_names = self._obs_map.names
        self.action_space = action_space(self.spec_reply)
        # The session, its sequence number and the exactly-once retries: one slot of the
        # transport's engine.
        self._engine = Engine(self._conn, [self.server], [0], 1, len(self.spec_reply.observation))
        self._task: dict | None = None
        self._pins: np.ndarray | None = None
        self._trace: list[tuple[float, float]] = []
        self._closed = False

    @property
    def _session(self) -> bytes | None:
        """The server session (``None`` before the first reset and after ``close``)."""
        return self._engine.sessions[0]

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        if "scenario" in options:
            self.scenario = options.pop("scenario")
        # Fields over the current scenario: the server merges them (``"preset"``).
        scenario = sc.with_overrides(self.scenario, options) if options else self.scenario
        # The episode seed: the given one, else drawn from the env's generator (seeded by
        # the first reset's seed), so a seeded sequence of resets is reproducible.
        ep_seed = int(seed) if seed is not None else int(self.np_random.integers(0, 2**63 - 1))
        text = sc.to_json(scenario)
        obs = None
        if self._session is not None:
            try:
                obs, task = self._engine.reset(0, ep_seed, text)
            except UnknownSession:
                # Reclaimed, or the server restarted: start a new session.
                self._engine.forget(0)
        if self._session is None:
            obs, task = self._engine.create([0], [ep_seed], [text], WIRE_MODE[self.mode])[0]
        self._task = task
        self._pins = np.asarray(task["pins_m"])
        self._trace = [tuple(self._pins[4:6])]
        info = {"task": task, "seed": ep_seed, "observation_names": self.observation_names, "reward_term_names": REWARD_TERMS}
        return self._obs_map(obs), info

    def step(self, action):
        if self._session is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        a = check_action(action, self.action_space)
        r = self._engine.step(0, a)
        self._pins = r["pins_m"]
        self._trace.append((float(r["pins_m"][4]), float(r["pins_m"][5])))
        info = {
            "time_s": r["time_s"],
            "vertical_error_m": r["vertical_error_m"],
            "joint_error_rad": np.array(r["joint_error_rad"]),
            "command": np.array(r["command"]),
            "tip_m": np.array(r["pins_m"][4:6]),
            "reward_terms": np.array(r["reward_terms"]),
            # What the ground did in the step (0 in free space) and the base's pitch.
            **{f: float(r[f]) for f in SOIL_FIELDS},
        }
        if len(r["surface_ahead"]):
            info["surface_ahead"] = np.array(r["surface_ahead"])
        if r["termination"]:
            info["termination"] = r["termination"]
        return self._obs_map(r["obs"], a), float(r["reward"]), bool(r["terminated"]), bool(r["truncated"]), info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        if self._task is None:
            raise gym.error.ResetNeeded("call reset() before render()")
        return draw(self._task, self._pins, self._trace)

    def close(self):
        """Closes the server session and the zenoh session; idempotent, and quiet when the
        server is already gone."""
        if self._closed:
            return
        self._closed = True
        self._engine.close()
        self._conn.close()
