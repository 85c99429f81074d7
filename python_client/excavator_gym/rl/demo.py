"""The end-to-end demo (``make demo``): start a server, train a residual policy on top of
TDCSA-ISS, compare it with the baseline on training and held-out scenarios, write the
plots, stop the server.

    excavator-demo [--bin target/release/excavator] [--out out] [--iterations 20]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

from . import compare, train_residual
from ..env import ExcavatorEnv
from ..tools.local_server import LocalServer
from .policy import load_policy
from ..render import write_png


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="excavator-demo", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--bin", default="target/release/excavator", help="the excavator binary")
    p.add_argument("--out", default="out", help="output folder")
    p.add_argument("--iterations", type=int, default=20, help="ARS iterations")
    a = p.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    server = LocalServer(a.bin, server_id=f"demo-{os.getpid()}")
    endpoint, server_id = server.endpoint, server.server_id
    print(f"== starting `excavator serve` on {endpoint} (server id {server_id})", file=sys.stderr)
    server.start()
    try:
        conn = ["--endpoint", endpoint, "--server-id", server_id]
        policy_path = out / "residual_policy.npz"
        print(f"== training a linear residual policy (ARS, {a.iterations} iterations)", file=sys.stderr)
        t0 = time.perf_counter()
        # 8 directions (the recipe's 16 would double the demo's time).
        train_residual.main(conn + ["--iterations", str(a.iterations), "--directions", "8", "--top", "8", "--out", str(policy_path)])
        print(f"== trained in {time.perf_counter() - t0:.0f} s; comparing with TDCSA-ISS (same seeds; * = held out)", file=sys.stderr)
        compare.main(conn + ["--policy", str(policy_path), "--plot", str(out / "compare.svg"), "--csv", str(out / "compare.csv")])
        # One frame of the policy at the end of a held-out gravel episode.
        pol = load_policy(str(policy_path))
        env = ExcavatorEnv(endpoint=endpoint, server_id=server_id, mode="residual", scenario="gravel-p30", render_mode="rgb_array")
        obs, _ = env.reset(seed=0)
        done = False
        while not done:
            obs, _, te, tr, _ = env.step(np.asarray(pol(obs[None]))[0])
            done = te or tr
        write_png(out / "demo_frame.png", env.render())
        env.close()
        print(f"== wrote {policy_path}, {out / 'compare.svg'}, {out / 'compare.csv'}, {out / 'demo_frame.png'}", file=sys.stderr)
    finally:
        server.stop()
        print("== server stopped", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
