"""Where the client looks for servers: the zenoh configuration and the key expressions of
``protocol/WIRE.md``."""

from __future__ import annotations

import json
from typing import Sequence

import zenoh

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
DEFAULT_TIMEOUT_S = 5.0

#: The liveliness tokens of every server, ``excavator/v1/<id>/alive``.
ALIVE_KEYS = "excavator/v1/*/alive"


def rpc_key(server_id: str) -> str:
    """Key expression of a server's queryable."""
    return f"excavator/v1/{server_id}/rpc"


def zenoh_config(endpoint: str | Sequence[str] | None = None, config: str | None = None) -> zenoh.Config:
    """The zenoh configuration: a JSON5 file if given (its own endpoints and security), else
    peer mode without listener or multicast scouting; ``endpoint`` (one or several) is
    added to the endpoints to connect to. Reconnection is retried every 0.1-0.5 s, so a
    restarted server is reached again quickly."""
    if config is not None:
        c = zenoh.Config.from_file(str(config))
    else:
        c = zenoh.Config()
        c.insert_json5("mode", '"peer"')
        c.insert_json5("listen/endpoints", "[]")
        c.insert_json5("scouting/multicast/enabled", "false")
        if endpoint is None:
            endpoint = DEFAULT_ENDPOINT
    if endpoint is not None:
        eps = [endpoint] if isinstance(endpoint, str) else list(endpoint)
        c.insert_json5("connect/endpoints", json.dumps(eps))
    c.insert_json5("connect/retry", '{"period_init_ms": 100, "period_max_ms": 500, "period_increase_factor": 2}')
    return c
