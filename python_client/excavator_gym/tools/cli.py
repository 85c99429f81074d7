"""Arguments shared by the command-line tools."""

from __future__ import annotations

import argparse

from ..transport.config import DEFAULT_TIMEOUT_S


def add_connection_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--endpoint", action="append", help="zenoh endpoint of a server (repeatable); default tcp/127.0.0.1:7447")
    p.add_argument("--config", help="zenoh JSON5 config file (routers, TLS, user/password)")
    p.add_argument("--server-id", action="append", help="server id(s) to use (repeatable); default: every discovered server")
    p.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT_S, help="seconds to wait for a server (default 5)")


def connection_kwargs(a: argparse.Namespace) -> dict:
    return {"endpoint": a.endpoint, "config": a.config, "server_id": a.server_id, "timeout": a.timeout}
