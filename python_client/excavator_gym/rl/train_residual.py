"""Trains a linear residual policy on top of TDCSA-ISS with augmented random search.

    excavator-train-residual [--budget-s 600] [--iterations N] [--out out/residual_policy.npz]

Augmented random search (ARS V2-t, Mania, Guy & Recht 2018) with numpy only: each
iteration draws ``--directions`` random perturbations of the weights, runs every training
scenario with ``W + nu * delta`` and ``W - nu * delta`` in one ``ExcavatorVectorEnv`` (all
rollouts are sub-environments of one batched request per step), and moves ``W`` along
the best ``--top`` directions. The policy (:class:`~excavator_gym.rl.policy.LinearPolicy`)
is linear in the observations and, with ``--phase-basis N``, in N Gaussian bumps of the
stroke's progress and a bias, and (``--highpass``, by default the joint velocities and
pressures) observations less their 0.5 s moving average, all normalised by running
statistics (ARS V2). The bumps let a linear policy learn a feed-forward correction by
phase of the stroke (TDCSA-ISS's start transient and its stop; feedback of the measured
error through the reference makes things worse, see docs/python.md). The high-passed inputs
let it damp the 3-6 Hz oscillation of the stroke, which is most of what remains once the
start is corrected: a single-scenario policy learns that from the raw pressures and
velocities, but their levels (the load's, the line's) differ from one scenario to the
next, so the same weights put a different offset on each; their swing does not.

The objective (``--objective ratio``, the default) is the mean over the iteration's
episodes of the policy's RMS vertical error divided by TDCSA-ISS's on the same scenario
and seed (the baseline runs on each iteration's seeds in the same batch), so every
scenario and parameter draw counts equally; in cm (``--objective cm``) the few hardest
draws (heavy payload with soft oil, up to ten times the typical error) decided every
update. A terminated episode costs 10 more; draws on which the baseline itself terminates
are left out. Common random numbers: every rollout of an iteration uses the same episode
seeds, which also draw the scenarios' parameter variations
(``scenarios.TRAIN_RANDOMIZATION``: payload 0-600 kg, bulk modulus +/-35 %, front mass
+/-20 %, valve gains +/-10 %, friction +/-20 %).

Model selection is fair: in the same batch as the perturbations, the current policy runs
every training scenario on ``--eval-seeds`` FIXED seeds, and so did the baseline (the zero
policy) at the start; the best policy is the one with the lowest objective on those fixed
seeds. Every improvement is written to ``--out`` at once (a checkpoint ``compare`` loads
directly), and an interrupt (Ctrl-C, SIGTERM) or the end of ``--budget-s`` stops the run
with the best policy saved. The run stops at whichever of ``--iterations`` and
``--budget-s`` comes first (no limit when neither is given is refused).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time
from pathlib import Path

import numpy as np

from .. import scenarios as sc
from ..tools.cli import add_connection_args, connection_kwargs
from .policy import DERIVED, LinearPolicy, input_dim
from .rollout import episode_cost, run_episodes
from ..vector import ExcavatorVectorEnv


#: The default ``--highpass`` inputs: joint velocities and pressures, whose swing a damping
#: feedback needs and whose level (the load's, the line's) differs between scenarios.
#: Chosen on ``compare --scenarios validation`` (10-minute runs: 0.495 -> 0.254 cm held
#: out there, against 0.318 cm without them and 0.293 cm with the commands and piston
#: errors added).
DEFAULT_HIGHPASS = ("qd_boom", "qd_arm", "qd_bucket", "p_pump1", "p_pump2", "p_head_boom", "p_head_arm", "p_head_bucket", "p_rod_boom", "p_rod_arm", "p_rod_bucket")


class RunningStats:
    """Running mean and variance of observations (Welford, batched)."""

    def __init__(self, dim: int):
        self.n = 0
        self.mean = np.zeros(dim)
        self.m2 = np.zeros(dim)

    def push(self, x: np.ndarray) -> None:
        x = np.asarray(x, dtype=np.float64).reshape(-1, self.mean.size)
        m = x.shape[0]
        if m == 0:
            return
        bm = x.mean(axis=0)
        bv = x.var(axis=0)
        tot = self.n + m
        d = bm - self.mean
        self.mean = self.mean + d * m / tot
        self.m2 = self.m2 + bv * m + d**2 * self.n * m / tot
        self.n = tot

    @property
    def std(self) -> np.ndarray:
        if self.n < 2:
            return np.ones_like(self.mean)
        # A floor of 1e-2 in the observation's own (physical) unit: constant elements
        # (a preview that is zero on one line) do not blow up the normalised input.
        return np.maximum(np.sqrt(self.m2 / self.n), 1e-2)


def direction_cells(directions: int, per_direction: int, n_cells: int) -> tuple[np.ndarray, np.ndarray]:
    """Which (scenario, seed) cells each direction runs on, ``(directions, per_direction)``:
    every cell when ``per_direction == n_cells``, else ``per_direction`` consecutive cells
    in turn, so the cells are shared out evenly (each gets ``directions * per_direction /
    n_cells`` directions when that divides). Also each direction's group: directions run on
    the same set of cells share a group, whose mean reward the update's ranking and scale
    are centred on."""
    cells = np.array([[(k * per_direction + j) % n_cells for j in range(per_direction)] for k in range(directions)])
    groups: dict[tuple, int] = {}
    group = np.array([groups.setdefault(tuple(sorted(row)), len(groups)) for row in cells.tolist()])
    return cells, group


def _save(policy: LinearPolicy, out: Path) -> None:
    """Writes atomically (a checkpoint is never half written)."""
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp.npz")
    policy.save(tmp)
    os.replace(tmp, out)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="excavator-train-residual", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_connection_args(p)
    p.add_argument("--out", default="out/residual_policy.npz", help="policy file to write (loaded by compare); rewritten on every improvement")
    p.add_argument("--iterations", type=int, default=None, help="most ARS iterations")
    p.add_argument("--budget-s", type=float, default=None, help="wall-clock budget, s (the run stops after the iteration that passes it)")
    p.add_argument("--directions", type=int, default=16, help="random directions per iteration")
    p.add_argument("--top", type=int, default=16, help="best directions used in the update (16 of 16: with the ratio objective every direction's difference is informative)")
    p.add_argument("--step-size", type=float, default=0.01, help="ARS step size alpha (0.02 with the 8 best of 16 directions drove policies into terminations within 20 iterations)")
    p.add_argument("--noise", type=float, default=0.01, help="perturbation scale nu (0.03 before the plant's retune)")
    p.add_argument("--rollout-seeds", type=int, default=1, help="fresh episode seeds per training scenario in each iteration")
    p.add_argument("--cells-per-direction", type=int, default=None, help="(scenario, seed) cells each direction is run on (default: all of them); fewer cells per direction buy more directions for the same rollouts, and the cells are shared out evenly")
    p.add_argument("--eval-seeds", type=int, default=3, help="fixed seeds per training scenario on which the best policy is chosen")
    p.add_argument("--objective", choices=("ratio", "cm"), default="ratio", help="ratio: mean over episodes of the policy's RMS over the baseline's on the same scenario and seed (the baseline runs on each iteration's seeds too); cm: mean RMS in cm (dominated by the hardest parameter draws)")
    p.add_argument("--phase-basis", type=int, default=20, help="Gaussian bumps of the stroke's progress (and a bias) added to the linear policy's inputs; 0: none")
    p.add_argument("--phase-products", default="", help="comma-separated observation names (e.g. q_boom, or ld_dir_boom: the direction of the reference piston velocities, see policy.DERIVED) multiplied by each progress bump and added to the inputs: a feed-forward by phase that scales with them; empty: none")
    p.add_argument("--highpass", default=",".join(DEFAULT_HIGHPASS), help="comma-separated observation names (e.g. qd_arm,p_head_boom) added to the inputs less their moving average (policy.HighPass): their swing without their level, which differs with the line, load and soil; empty string: none; default: joint velocities and pressures)")
    p.add_argument("--highpass-tau-s", type=float, default=0.5, help="time constant of --highpass's moving average, s")
    p.add_argument("--channels", default="0,1,2", help="residual elements the policy drives (0 normal offset, 1 tangent offset, 2 attack angle); the others stay zero")
    p.add_argument("--inputs", default="all", help="observations the policy reads: 'all' or comma-separated names of the spec's observation fields (q_boom, qd_arm, vertical_error, ...); the weights of the others stay zero (fewer weights: a better gradient estimate per iteration)")
    p.add_argument("--scenarios", default="default", help="'default' (excavator_gym.scenarios.TRAIN_SCENARIOS) or a JSON file")
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)
    if a.iterations is None and a.budget_s is None:
        p.error("give --iterations, --budget-s or both")

    train = sc.TRAIN_SCENARIOS if a.scenarios == "default" else [s for s, _ in sc.load_file(a.scenarios)]
    S, K, E, M = len(train), a.directions, a.eval_seeds, a.rollout_seeds
    ratio = a.objective == "ratio"
    channels = sorted({int(c) for c in a.channels.split(",") if c.strip()})
    if not channels or any(c not in (0, 1, 2) for c in channels):
        p.error("--channels: a comma-separated subset of 0, 1, 2")
    chan_mask = np.isin(np.arange(3), channels).astype(float)[None, :, None]  # (1, 3, 1)
    n_cells = S * M
    C = n_cells if a.cells_per_direction is None else a.cells_per_direction
    if not 1 <= C <= n_cells:
        p.error(f"--cells-per-direction: between 1 and {n_cells} (training scenarios x rollout seeds)")
    top = min(a.top, K)
    cells_k, dir_group = direction_cells(K, C, n_cells)
    rng = np.random.default_rng(a.seed)
    # Sub-environments: [direction k][sign +/-][scenario s][seed m]; then (ratio objective)
    # the baseline on each scenario and seed of the iteration; then the current policy on
    # each scenario and fixed seed.
    layout = [(k, sign, *divmod(int(cells_k[k, j]), M)) for k in range(K) for sign in (0, 1) for j in range(C)]
    n_pert = len(layout)
    cells = [(s, m) for s in range(S) for m in range(M)]
    n_base = len(cells) if ratio else 0
    evals = [(s, e) for s in range(S) for e in range(E)]
    eval_seeds = [1_000_003 * (a.seed + 1) + 7919 * s + e for s, e in evals]
    scen = [train[s] for _, _, s, _ in layout] + [train[s] for s, _ in cells][:n_base] + [train[s] for s, _ in evals]
    venv = ExcavatorVectorEnv(len(scen), mode="residual", scenario=scen, **connection_kwargs(a))
    obs_dim = venv.single_observation_space.shape[0]
    names = [f.name for f in venv.servers[0].spec.observation]
    if a.inputs == "all":
        inputs = list(range(obs_dim))
    else:
        want = [x.strip() for x in a.inputs.split(",") if x.strip()]
        unknown = [x for x in want if names is None or x not in names]
        if unknown:
            venv.close()
            p.error(f"--inputs: unknown observation names {unknown} (the spec has {names})")
        inputs = sorted(names.index(x) for x in want)
    want_prod = [x.strip() for x in a.phase_products.split(",") if x.strip()]
    ext_names = list(names) + list(DERIVED)
    bad_prod = [x for x in want_prod if x not in ext_names]
    if bad_prod or (want_prod and a.phase_basis <= 0):
        venv.close()
        p.error(f"--phase-products: unknown observation names {bad_prod} (the spec has {names}, and {list(DERIVED)} are derived)" if bad_prod else "--phase-products needs --phase-basis > 0")
    products = [ext_names.index(x) for x in want_prod]
    want_hp = [x.strip() for x in a.highpass.split(",") if x.strip()]
    bad_hp = [x for x in want_hp if x not in names]
    if bad_hp or not a.highpass_tau_s > 0:
        venv.close()
        p.error(f"--highpass: unknown observation names {bad_hp} (the spec has {names})" if bad_hp else "--highpass-tau-s must be > 0")
    highpass = [names.index(x) for x in want_hp]
    raw_dim = input_dim(obs_dim, a.phase_basis, len(products), len(highpass))
    feat_dim = raw_dim + (1 if a.phase_basis > 0 else 0)
    W = np.zeros((3, feat_dim))
    in_mask = np.ones(feat_dim)
    in_mask[:obs_dim] = np.isin(np.arange(obs_dim), inputs)
    stats = RunningStats(raw_dim)
    dirs_idx = np.array([k for k, _, _, _ in layout])
    sign_of = np.array([(+1.0 if sg == 0 else -1.0) for _, sg, _, _ in layout])
    cell_of = np.array([s * M + m for _, _, s, m in layout])
    history: list[dict] = []
    out = Path(a.out)
    t0 = time.perf_counter()
    meta = {"algorithm": "ARS V2-t (numpy)", "objective": a.objective, "directions": K, "top": top, "step_size": a.step_size, "noise": a.noise,
            "rollout_seeds": M, "cells_per_direction": C, "phase_basis": a.phase_basis, "phase_products": want_prod, "highpass": want_hp, "highpass_tau_s": a.highpass_tau_s, "channels": channels, "inputs": [names[i] for i in inputs] if names else inputs, "train_scenarios": train, "eval_seeds": eval_seeds, "seed": a.seed}

    def policy(W_, mean, std):
        return LinearPolicy(W_, mean, std, meta, phase_basis=a.phase_basis, phase_products=products, highpass=highpass, highpass_tau_s=a.highpass_tau_s)

    def on_term(signum, frame):
        raise KeyboardInterrupt

    old_term = signal.signal(signal.SIGTERM, on_term) if hasattr(signal, "SIGTERM") else None
    best = None
    stop = "iterations"
    n_ev = len(evals)
    try:
        # The baseline (the zero policy) on the fixed evaluation seeds; its states start the
        # normalisation.
        inputs0 = policy(np.zeros((3, feat_dim)), np.zeros(raw_dim), np.ones(raw_dim))

        def zero(o):
            stats.push(inputs0.raw(o))
            return np.zeros((venv.num_envs, 3))

        eps = run_episodes(venv, zero, [0] * (n_pert + n_base) + eval_seeds)
        ev0 = eps[n_pert + n_base:]
        base_eval_rms = np.array([e.metrics()["rms_vertical_error_cm"] for e in ev0])
        base_eval_term = np.array([e.terminated for e in ev0])
        base_rms = float(base_eval_rms.mean())
        c0, eval_keep = episode_cost(base_eval_rms, base_eval_term, base_eval_rms if ratio else None, base_eval_term)
        base_score = float(c0[eval_keep].mean())
        unit = "x baseline" if ratio else "cm"
        print(f"baseline TDCSA-ISS: mean RMS vertical error {base_rms:.4f} cm on {S} training scenarios x {E} fixed seeds ({int(base_eval_term.sum())} terminated{', left out of the ratio' if ratio and base_eval_term.any() else ''}); objective {a.objective}", file=sys.stderr)
        best = (base_score, W.copy(), stats.mean.copy(), stats.std.copy(), 0, base_rms)
        meta.update(baseline_rms_cm=base_rms, policy_rms_cm=base_rms, baseline_score=base_score, policy_score=base_score, iterations=0, history=history)
        _save(policy(W, stats.mean, stats.std), out)
        it = 0
        while True:
            if a.iterations is not None and it >= a.iterations:
                stop = "iterations"
                break
            if a.budget_s is not None and time.perf_counter() - t0 >= a.budget_s:
                stop = "budget"
                break
            it += 1
            delta = rng.standard_normal((K, 3, feat_dim)) * chan_mask * in_mask
            mean, std = stats.mean.copy(), stats.std.copy()
            Ws = np.concatenate([W[None] + a.noise * sign_of[:, None, None] * delta[dirs_idx], np.zeros((n_base, 3, feat_dim)), np.repeat(W[None], n_ev, axis=0)])
            seeds = [int(x) for x in rng.integers(0, 2**62, size=S * M)]
            ep_seeds = [seeds[s * M + m] for _, _, s, m in layout] + seeds[:n_base] + eval_seeds
            feats = policy(W, mean, std)  # a fresh high-pass state for this batch of episodes
            seen = []

            def act(o):
                raw = feats.raw(o)
                seen.append(raw[:n_pert])
                return np.clip(np.einsum("nij,nj->ni", Ws, feats.normalised(raw)), -1.0, 1.0)

            eps = run_episodes(venv, act, ep_seeds)
            for raw in seen:
                stats.push(raw)
            rms = np.array([e.metrics()["rms_vertical_error_cm"] for e in eps])
            term = np.array([e.terminated for e in eps], dtype=float)
            base_iter = rms[n_pert:n_pert + n_base][cell_of] if ratio else None
            base_term_iter = term[n_pert:n_pert + n_base][cell_of] if ratio else None
            cost, keep = episode_cost(rms[:n_pert], term[:n_pert], base_iter, base_term_iter)
            keep = keep.reshape(K, 2, C)
            # A direction whose cells were all left out (the baseline terminated there) gets
            # no difference.
            r = -(cost.reshape(K, 2, C) * keep).sum(axis=2) / np.maximum(keep.sum(axis=2), 1)  # (K, 2): +, -
            # Rewards centred on the mean of the directions run on the same cells: with
            # fewer cells per direction than cells, the scenarios' own differences would
            # otherwise decide the ranking and the scale (a constant shift with all cells).
            rc = r.copy()
            if C < n_cells:
                for g in range(int(dir_group.max()) + 1):
                    rc[dir_group == g] -= r[dir_group == g].mean()
            ev_rms = rms[n_pert + n_base:]
            c_ev, _ = episode_cost(ev_rms, term[n_pert + n_base:], base_eval_rms if ratio else None)
            cur = float(c_ev[eval_keep].mean())
            cur_cm = float(ev_rms.mean())
            improved = cur < best[0]
            if improved:
                best = (cur, W.copy(), mean, std, it, cur_cm)
                meta.update(policy_rms_cm=cur_cm, policy_score=cur, iterations=it, best_iteration=it, elapsed_s=time.perf_counter() - t0)
                _save(policy(W, mean, std), out)
            order = np.argsort(-np.maximum(rc[:, 0], rc[:, 1]))[:top]
            sigma = rc[order].std() + 1e-12
            W = W + (a.step_size / (top * sigma)) * np.einsum("k,kij->ij", r[order, 0] - r[order, 1], delta[order])
            ran = keep.any(axis=(1, 2))
            best_dir = float(-r[ran].max()) if ran.any() else float("nan")
            history.append({"iteration": it, "score": cur, "rms_cm": cur_cm, "best_direction_score": best_dir, "elapsed_s": time.perf_counter() - t0})
            print(f"iteration {it:4d}: policy {cur:.4f} {unit} ({cur_cm:.4f} cm) on fixed seeds (baseline {base_score:.4f}, best {best[0]:.4f}){' *saved' if improved else ''}, best direction {best_dir:.4f}, {time.perf_counter() - t0:6.1f} s", file=sys.stderr)
    except KeyboardInterrupt:
        stop = "interrupted"
        print("interrupted: the best policy so far is saved", file=sys.stderr)
    finally:
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)
        venv.close()
    if best is None:
        return 130
    best_score, W_best, mean_best, std_best, best_it, best_cm = best
    meta.update(policy_rms_cm=best_cm, policy_score=best_score, best_iteration=best_it, iterations=len(history), elapsed_s=time.perf_counter() - t0, stopped_by=stop)
    _save(policy(W_best, mean_best, std_best), out)
    print(json.dumps({"out": str(out), "baseline_rms_cm": meta["baseline_rms_cm"], "policy_rms_cm": best_cm, "baseline_score": meta["baseline_score"], "policy_score": best_score, "best_iteration": best_it, "iterations": len(history), "stopped_by": stop}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
