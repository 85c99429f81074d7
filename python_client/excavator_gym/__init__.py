"""Python client of the excavator simulation server: Gymnasium environments over zenoh.

What users import:

- :class:`ExcavatorEnv` (:mod:`excavator_gym.env`; ``gymnasium.make("excavator_gym/StraightLine-v0", ...)``)
  and :class:`ExcavatorVectorEnv` (:mod:`excavator_gym.vector`; ``gymnasium.make_vec(...,
  vectorization_mode="vector_entry_point")``);
- :mod:`excavator_gym.sb3` (a stable-baselines3 ``VecEnv``), :mod:`excavator_gym.spaces`
  (the spaces and the action check), :mod:`excavator_gym.scenarios` (the scenario sets)
  and :mod:`excavator_gym.errors` (the typed exceptions).

Below them: :mod:`excavator_gym.transport` (the wire format of ``protocol/WIRE.md``, its
fast paths and the zenoh client). Above them: :mod:`excavator_gym.rl` (the commands
``excavator-train-residual``, ``excavator-train-sb3``, ``excavator-compare``,
``excavator-demo``) and :mod:`excavator_gym.tools` (``excavator-bench``, a local server).
"""

import gymnasium

from .errors import (
    ExcavatorError,
    InvalidAction,
    ProtocolError,
    RequestTimeout,
    ServerError,
    ServerUnavailable,
)
from .transport.wire import (
    MAX_MESSAGE_BYTES,
    PROTOCOL_VERSION,
    WireError,
    decode_request,
    decode_response,
    encode_request,
    encode_response,
)
from .env import ExcavatorEnv
from .vector import ExcavatorVectorEnv

ENV_ID = "excavator_gym/StraightLine-v0"

#: The id to use in a process that has not imported ``excavator_gym`` (RLlib env runners,
#: ``AsyncVectorEnv`` workers started with spawn): Gymnasium imports the module before
#: the colon, which registers the environment.
IMPORTABLE_ENV_ID = f"excavator_gym:{ENV_ID}"

#: Steps of the default episode: the 8 s motion and 1 s settle at 100 Hz.
MAX_EPISODE_STEPS = 900

if ENV_ID not in gymnasium.registry:
    gymnasium.register(
        id=ENV_ID,
        entry_point="excavator_gym.env:ExcavatorEnv",
        vector_entry_point="excavator_gym.vector:ExcavatorVectorEnv",
        max_episode_steps=MAX_EPISODE_STEPS,
    )

__all__ = [
    "ENV_ID",
    "IMPORTABLE_ENV_ID",
    "MAX_EPISODE_STEPS",
    "ExcavatorEnv",
    "ExcavatorError",
    "ExcavatorVectorEnv",
    "InvalidAction",
    "MAX_MESSAGE_BYTES",
    "PROTOCOL_VERSION",
    "ProtocolError",
    "RequestTimeout",
    "ServerError",
    "ServerUnavailable",
    "WireError",
    "decode_request",
    "decode_response",
    "encode_request",
    "encode_response",
]
