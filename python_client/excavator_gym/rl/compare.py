"""Compares a residual policy with the TDCSA-ISS baseline on the same seeds and scenarios.

    excavator-compare --policy out/residual_policy.npz [--scenarios default|FILE]
                      [--seeds 2] [--json] [--plot out/compare.svg] [--csv out/compare.csv]

``--policy`` is a ``.npz`` saved by ``train_residual``, ``MODULE:CALLABLE`` or
``path/file.py:CALLABLE`` (a callable from ``(N, OBS_DIM)`` float32 observations, the
layout of :data:`~excavator_gym.transport.observation_layout.OBSERVATION`, to ``(N, 3)``
residuals in [-1, 1]), or ``zero``. The baseline is the zero residual, which is exactly
TDCSA-ISS. Both run in one ``ExcavatorVectorEnv`` in residual mode, every (scenario, seed)
once with each, with the same episode seeds. The default scenarios are the paper's grid
plus inclines, a payload and an oil stiffness that the default training set does not
contain (``held_out``).

The table gives per scenario the max, RMS and mean vertical error (cm), the largest joint
error (deg, worst of boom, arm and bucket) and the effort (time mean of the squared
command, averaged over the three valves) and the number of episodes that terminated early
(a terminated episode's metrics cover only the steps it ran), for the baseline and the
policy, and the means (terminations: the sums) over the training and the held-out
scenarios.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np

from .. import scenarios as sc
from ..tools.cli import add_connection_args, connection_kwargs
from .policy import load_policy
from .rollout import Episode, run_episodes
from ..vector import ExcavatorVectorEnv

METRICS = ("max_abs_vertical_error_cm", "rms_vertical_error_cm", "mean_vertical_error_cm")


def paired_episodes(policy, scenarios: list[sc.Scenario], seeds: list[int], **conn) -> tuple[list[Episode], list[Episode]]:
    """The baseline's (the zero residual) and the policy's episodes, one each per
    (scenario, seed) in that order, stepped together in one vector env with the same
    episode seeds."""
    n = len(scenarios)
    venv = ExcavatorVectorEnv(2 * n, mode="residual", scenario=list(scenarios) * 2, **conn)
    try:
        def act(obs):
            a = np.zeros((2 * n, 3), dtype=np.float32)
            a[n:] = np.asarray(policy(obs[n:]), dtype=np.float32).reshape(n, 3)
            return a

        eps = run_episodes(venv, act, list(seeds) * 2)
    finally:
        venv.close()
    return eps[:n], eps[n:]


def compare(policy, scenarios: list[tuple[sc.Scenario, bool]], seeds: list[int], **conn) -> list[dict]:
    """One row per (scenario, seed, controller) with the episode's metrics."""
    runs = [(s, held, seed) for s, held in scenarios for seed in seeds]
    base, pol = paired_episodes(policy, [s for s, _, _ in runs], [seed for _, _, seed in runs], **conn)
    rows = []
    for k, (s, held, seed) in enumerate(runs):
        for who, ep in (("tdcsa-iss", base[k]), ("policy", pol[k])):
            rows.append({"scenario": sc.name_of(s), "held_out": held, "seed": seed, "controller": who, **ep.metrics()})
    return rows


def summarize(rows: list[dict]) -> list[dict]:
    """Per scenario and controller, the means over seeds; then the means over training and
    held-out scenarios."""
    keys = []
    for r in rows:
        k = (r["scenario"], r["held_out"])
        if k not in keys:
            keys.append(k)
    out = []
    for name, held in keys + [("mean (training)", False), ("mean (held out)", True)]:
        row = {"scenario": name, "held_out": held}
        for who in ("tdcsa-iss", "policy"):
            if name.startswith("mean ("):
                sel = [r for r in rows if r["controller"] == who and r["held_out"] == held]
            else:
                sel = [r for r in rows if r["controller"] == who and r["scenario"] == name]
            if not sel:
                row = None
                break
            row[who] = {
                **{m: float(np.mean([r[m] for r in sel])) for m in METRICS},
                "max_joint_error_deg": float(np.mean([max(r["max_abs_joint_error_deg"]) for r in sel])),
                "effort": float(np.mean([np.mean(r["effort"]) for r in sel])),
                "terminated": int(sum(r["terminated"] for r in sel)),
            }
        if row is not None:
            out.append(row)
    return out


def table(summary: list[dict]) -> str:
    head = f"{'scenario':<22}{'held out':>9} | {'max cm':>15} | {'RMS cm':>15} | {'mean cm':>15} | {'joint deg':>13} | {'effort':>13} | {'terminated':>10}"
    sub = f"{'':<22}{'':>9} | {'ISS':>7} {'policy':>7} | {'ISS':>7} {'policy':>7} | {'ISS':>7} {'policy':>7} | {'ISS':>6} {'pol':>6} | {'ISS':>6} {'pol':>6} | {'ISS':>4} {'pol':>5}"
    lines = [head, sub, "-" * len(head)]
    for r in summary:
        b, p = r["tdcsa-iss"], r["policy"]
        if r["scenario"].startswith("mean (") and lines[-1][0] != "-":
            lines.append("-" * len(head))
        lines.append(
            f"{r['scenario']:<22}{'yes' if r['held_out'] else 'no':>9} | "
            f"{b['max_abs_vertical_error_cm']:7.3f} {p['max_abs_vertical_error_cm']:7.3f} | "
            f"{b['rms_vertical_error_cm']:7.3f} {p['rms_vertical_error_cm']:7.3f} | "
            f"{b['mean_vertical_error_cm']:7.3f} {p['mean_vertical_error_cm']:7.3f} | "
            f"{b['max_joint_error_deg']:6.3f} {p['max_joint_error_deg']:6.3f} | "
            f"{b['effort']:6.3f} {p['effort']:6.3f} | "
            f"{b['terminated']:4d} {p['terminated']:5d}"
        )
    return "\n".join(lines)


def write_svg(summary: list[dict], path: str) -> None:
    """Grouped bars of the RMS and max vertical error per scenario, baseline vs policy."""
    rows = summary
    w, h, left, top, bottom = 900, 420, 60, 40, 130
    n = len(rows)
    vmax = max(max(r[c]["max_abs_vertical_error_cm"] for c in ("tdcsa-iss", "policy")) for r in rows) * 1.1 or 1.0
    slot = (w - left - 20) / n
    bw = slot / 5
    y = lambda v: top + (h - top - bottom) * (1 - v / vmax)  # noqa: E731
    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif" font-size="11">',
             f'<rect width="{w}" height="{h}" fill="white"/>',
             f'<text x="{w / 2}" y="20" text-anchor="middle" font-size="14">Vertical error: TDCSA-ISS vs residual policy (RMS solid, max light)</text>']
    for t in np.linspace(0, vmax, 6):
        parts.append(f'<line x1="{left}" x2="{w - 20}" y1="{y(t):.1f}" y2="{y(t):.1f}" stroke="#ddd"/>')
        parts.append(f'<text x="{left - 5}" y="{y(t) + 4:.1f}" text-anchor="end">{t:.1f}</text>')
    parts.append(f'<text x="15" y="{(top + h - bottom) / 2}" transform="rotate(-90 15 {(top + h - bottom) / 2})" text-anchor="middle">cm</text>')
    colors = {"tdcsa-iss": ("#1f77b4", "#aec7e8"), "policy": ("#d62728", "#ff9896")}
    for i, r in enumerate(rows):
        x0 = left + i * slot + bw * 0.5
        for j, c in enumerate(("tdcsa-iss", "policy")):
            for k, (m, col) in enumerate((("max_abs_vertical_error_cm", colors[c][1]), ("rms_vertical_error_cm", colors[c][0]))):
                v = r[c][m]
                x = x0 + (2 * j + k) * bw
                parts.append(f'<rect x="{x:.1f}" y="{y(v):.1f}" width="{bw * 0.9:.1f}" height="{h - bottom - y(v):.1f}" fill="{col}"/>')
        lx = x0 + 2 * bw
        label = r["scenario"] + (" *" if r["held_out"] else "")
        parts.append(f'<text x="{lx:.1f}" y="{h - bottom + 12}" transform="rotate(40 {lx:.1f} {h - bottom + 12})">{label}</text>')
    parts.append(f'<rect x="{w - 230}" y="30" width="10" height="10" fill="#1f77b4"/><text x="{w - 215}" y="39">TDCSA-ISS</text>')
    parts.append(f'<rect x="{w - 140}" y="30" width="10" height="10" fill="#d62728"/><text x="{w - 125}" y="39">policy (* held out)</text>')
    parts.append("</svg>")
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text("\n".join(parts))


def write_csv(rows: list[dict], path: str) -> None:
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        wr = csv.writer(f)
        wr.writerow(["scenario", "held_out", "seed", "controller", *METRICS, "max_joint_error_deg", "effort", "terminated"])
        for r in rows:
            wr.writerow([r["scenario"], r["held_out"], r["seed"], r["controller"], *(r[m] for m in METRICS), max(r["max_abs_joint_error_deg"]), float(np.mean(r["effort"])), r["terminated"]])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="excavator-compare", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_connection_args(p)
    p.add_argument("--policy", required=True, help="PATH.npz, MODULE:CALLABLE, file.py:CALLABLE or 'zero'")
    p.add_argument("--scenarios", default="default", help="'default', 'validation' (excavator_gym.scenarios.VALIDATION_SCENARIOS: for developing a recipe without the held-out set) or a JSON file (a list of scenarios; a dict may carry \"held_out\": true)")
    p.add_argument("--seeds", type=int, default=2, help="episode seeds per scenario (0, 1, ...)")
    p.add_argument("--json", action="store_true", help="print the per-run rows and the summary as JSON on stdout")
    p.add_argument("--plot", help="write an SVG bar chart")
    p.add_argument("--csv", help="write the per-run rows as CSV")
    a = p.parse_args(argv)
    policy = load_policy(a.policy)
    scen = {"default": sc.COMPARE_SCENARIOS, "validation": sc.VALIDATION_SCENARIOS}.get(a.scenarios) or sc.load_file(a.scenarios)
    rows = compare(policy, scen, list(range(a.seeds)), **connection_kwargs(a))
    summary = summarize(rows)
    if a.json:
        print(json.dumps({"runs": rows, "summary": summary}))
    else:
        print(table(summary))
    if a.plot:
        write_svg(summary, a.plot)
    if a.csv:
        write_csv(rows, a.csv)
    return 0


if __name__ == "__main__":
    sys.exit(main())
