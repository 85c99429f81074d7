"""compare, train_residual and the policy loader against a real server."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from excavator_gym.rl import compare as cmp
from excavator_gym.rl import train_residual
from excavator_gym.rl.policy import LinearPolicy, load_policy
from excavator_gym.transport.observation_layout import OBSERVATION

OBSERVATION_NAMES = [f[0] for f in OBSERVATION]
OBS_DIM = len(OBSERVATION)


def test_zero_policy_equals_the_baseline_row_for_row(server):
    scen = [("free-0", False), ({"preset": "gravel-0", "line": {"incline_deg": 5.0}, "name": "g5"}, True)]
    rows = cmp.compare(load_policy("zero"), scen, [0, 1], endpoint=server.endpoint, server_id=[server.server_id])
    assert len(rows) == 8
    for b, p in zip(rows[::2], rows[1::2]):
        assert b["controller"] == "tdcsa-iss" and p["controller"] == "policy"
        assert {k: v for k, v in b.items() if k != "controller"} == {k: v for k, v in p.items() if k != "controller"}
    s = cmp.summarize(rows)
    assert [r["scenario"] for r in s] == ["free-0", "g5", "mean (training)", "mean (held out)"]
    # Seeds without randomisation or noise give the same episode.
    assert rows[0]["rms_vertical_error_cm"] == rows[2]["rms_vertical_error_cm"]


def test_a_policy_from_module_callable_changes_the_result(server, tmp_path):
    mod = tmp_path / "mypolicy.py"
    mod.write_text("import numpy as np\ndef push_boom(obs):\n    return np.tile([0.5, 0.0, 0.0], (len(obs), 1))\n")
    pol = load_policy(f"{mod}:push_boom")
    rows = cmp.compare(pol, [("free-0", False)], [0], endpoint=server.endpoint, server_id=[server.server_id])
    assert rows[0]["rms_vertical_error_cm"] != rows[1]["rms_vertical_error_cm"]
    with pytest.raises(AttributeError, match="nothing"):
        load_policy(f"{mod}:nothing")
    with pytest.raises(FileNotFoundError):
        load_policy(str(tmp_path / "missing.npz"))


def test_policy_files_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    p = LinearPolicy(rng.normal(size=(3, 37)), rng.normal(size=37), rng.uniform(1, 2, size=37), {"note": "x"})
    p.save(tmp_path / "p.npz")
    q = load_policy(str(tmp_path / "p.npz"))
    obs = rng.normal(size=(5, 37)).astype(np.float32)
    assert np.array_equal(p(obs), q(obs)) and q.meta == {"note": "x"}
    assert np.all(np.abs(q(obs * 1e6)) <= 1.0)


def test_phase_basis_policy_round_trips_and_is_a_feed_forward_of_progress(tmp_path):
    rng = np.random.default_rng(1)
    nb = 8
    W = np.zeros((3, 37 + nb + 1))
    W[0, 37 + 3] = 0.7  # one bump's weight, on the normal offset only
    p = LinearPolicy(W, np.zeros(37 + nb), np.ones(37 + nb), {"note": "ff"}, phase_basis=nb)
    p.save(tmp_path / "p.npz")
    q = load_policy(str(tmp_path / "p.npz"))
    assert q.phase_basis == nb
    obs = rng.normal(size=(5, 37)).astype(np.float32)
    obs[:, 35] = np.linspace(0, 1, 5)
    assert np.array_equal(p(obs), q(obs))
    # The bump centred at 3/7 of the stroke: largest there, the same for any other input.
    prog = np.linspace(0.0, 1.0, 701)
    o = np.zeros((701, 37), dtype=np.float32)
    o[:, 35] = prog
    a = q(o)
    assert abs(prog[np.argmax(a[:, 0])] - 3 / 7) < 2e-3 and np.isclose(a[:, 0].max(), 0.7, atol=1e-6)
    assert np.all(a[:, 1:] == 0.0)
    o2 = o.copy()
    o2[:, :35] = rng.normal(size=(701, 35))
    assert np.array_equal(a, q(o2))
    # A policy file written before phase bases existed loads as before.
    np.savez(tmp_path / "old.npz", W=np.ones((3, 37)), mean=np.zeros(37), std=np.ones(37), meta=np.array("{}"))
    assert load_policy(str(tmp_path / "old.npz")).phase_basis == 0
    with pytest.raises(ValueError, match="phase basis"):
        LinearPolicy(np.zeros((3, 37)), np.zeros(37 + nb), np.ones(37 + nb), phase_basis=nb)


def test_phase_products_scale_a_bump_by_an_observation(tmp_path):
    nb, prod = 6, [21, 22, 23]  # the reference piston velocities
    dim = 37 + nb * (1 + len(prod))
    W = np.zeros((3, dim + 1))
    W[0, 37 + nb + 2 * len(prod) + 1] = 0.5  # bump 2 times ld_arm, on the normal offset
    p = LinearPolicy(W, np.zeros(dim), np.ones(dim), {}, phase_basis=nb, phase_products=prod)
    p.save(tmp_path / "p.npz")
    q = load_policy(str(tmp_path / "p.npz"))
    assert q.phase_products == tuple(prod) and q.obs_dim == 37
    o = np.zeros((3, 37), dtype=np.float32)
    o[:, 35] = 2 / 5  # at bump 2's centre
    o[:, 22] = [0.0, 0.2, -0.4]
    assert np.allclose(q(o)[:, 0], 0.5 * o[:, 22]) and np.all(q(o)[:, 1:] == 0.0)
    o[:, 35] = 1.0  # far from bump 2: a small fraction of it
    assert np.all(np.abs(q(o)[:, 0]) < 0.5 * 0.4 * np.exp(-0.5 * 3**2) * 1.01)
    with pytest.raises(ValueError, match="phase basis"):
        LinearPolicy(np.zeros((3, 37)), np.zeros(37), np.ones(37), phase_products=[21])
    # Index 37 is the first derived value: the direction of the reference piston
    # velocities, which does not scale with the speed and fades out at rest.
    W = np.zeros((3, 37 + 2 * nb + 1))
    W[0, 37 + nb + 2] = 1.0  # bump 2 times ld_dir_boom
    d = LinearPolicy(W, np.zeros(37 + 2 * nb), np.ones(37 + 2 * nb), {}, phase_basis=nb, phase_products=[37])
    o = np.zeros((3, 37), dtype=np.float32)
    o[:, 35] = 2 / 5
    o[:, 21:24] = [[0.3, 0.4, 0.0], [0.03, 0.04, 0.0], [0.0, 0.0, 0.0]]
    a = d(o)[:, 0]
    assert np.isclose(a[0], 0.3 / np.hypot(0.5, 0.02), atol=1e-6) and np.isclose(a[1], 0.03 / np.hypot(0.05, 0.02), atol=1e-6) and a[2] == 0.0


def test_ratio_objective_counts_every_episode_equally_and_skips_baseline_failures():
    rms = np.array([1.0, 10.0, 0.5, 3.0])
    base = np.array([2.0, 20.0, 0.5, 30.0])
    term = np.array([0.0, 0.0, 1.0, 0.0])
    base_term = np.array([False, False, False, True])
    cost, keep = train_residual.episode_cost(rms, term, base, base_term)
    assert np.allclose(cost, [0.5, 0.5, 11.0, 0.1]) and keep.tolist() == [True, True, True, False]
    cost_cm, keep_cm = train_residual.episode_cost(rms, term, None, base_term)
    assert np.allclose(cost_cm, [1.0, 10.0, 10.5, 3.0]) and keep_cm.all()


def test_train_residual_beats_the_baseline_on_its_training_scenario(server, tmp_path):
    scen = tmp_path / "train.json"
    scen.write_text(json.dumps(["free-0"]))
    out = tmp_path / "pol.npz"
    rc = train_residual.main([
        "--endpoint", server.endpoint, "--server-id", server.server_id, "--scenarios", str(scen),
        "--iterations", "24", "--directions", "6", "--top", "3", "--out", str(out),
    ])
    assert rc == 0
    pol = load_policy(str(out))
    # The default recipe: progress bumps and the high-passed velocities and pressures (its
    # first updates are worse here: on the real-ground plant 12 iterations found no better one,
    # 24 do).
    assert pol.phase_basis == 20 and len(pol.highpass) == len(train_residual.DEFAULT_HIGHPASS) == 11
    assert pol.meta["policy_rms_cm"] < pol.meta["baseline_rms_cm"]
    # Checked independently by compare on the training scenario, fixed seeds.
    rows = cmp.compare(pol, [("free-0", False)], [0], endpoint=server.endpoint, server_id=[server.server_id])
    base, learned = rows
    assert learned["rms_vertical_error_cm"] < base["rms_vertical_error_cm"], (base, learned)


def test_train_residual_channels_and_inputs_restrict_the_weights(server, tmp_path):
    scen = tmp_path / "train.json"
    scen.write_text(json.dumps(["free-0"]))
    out = tmp_path / "pol.npz"
    conn = ["--endpoint", server.endpoint, "--server-id", server.server_id, "--scenarios", str(scen)]
    rc = train_residual.main(conn + ["--iterations", "4", "--directions", "4", "--phase-basis", "5", "--channels", "0",
                                     "--inputs", "q_boom,vertical_error", "--highpass", "", "--eval-seeds", "1", "--out", str(out)])
    assert rc == 0
    last = LinearPolicy.load(out)
    # The observation, five bumps and the bias.
    assert last.W.shape == (3, OBS_DIM + 5 + 1) and last.phase_basis == 5
    assert last.meta["channels"] == [0] and last.meta["inputs"] == ["q_boom", "vertical_error"]
    assert np.all(last.W[1:] == 0.0)
    free = np.zeros(OBS_DIM + 5 + 1, dtype=bool)
    free[[OBSERVATION_NAMES.index("q_boom"), OBSERVATION_NAMES.index("vertical_error")]] = True
    free[OBS_DIM:] = True
    assert np.all(last.W[0, ~free] == 0.0)
    # Deterministic (fixed seeds, no randomisation): an improvement was found, so the saved
    # weights are not the zero start.
    assert last.meta["best_iteration"] >= 1 and np.any(last.W[0, free] != 0.0)
    with pytest.raises(SystemExit):
        train_residual.main(conn + ["--iterations", "1", "--inputs", "no_such_observation", "--out", str(out)])


def test_compare_cli_json_and_plot(server, tmp_path):
    svg, csvp = tmp_path / "c.svg", tmp_path / "c.csv"
    out = subprocess.run(
        [sys.executable, "-m", "excavator_gym.rl.compare", "--endpoint", server.endpoint, "--server-id", server.server_id, "--policy", "zero",
         "--scenarios", str(_write(tmp_path / "s.json", ["free-p30"])), "--seeds", "1", "--json", "--plot", str(svg), "--csv", str(csvp)],
        capture_output=True, text=True, check=True,
    )
    doc = json.loads(out.stdout)
    assert {r["controller"] for r in doc["runs"]} == {"tdcsa-iss", "policy"}
    assert doc["summary"][0]["scenario"] == "free-p30"
    assert doc["runs"][0]["max_abs_vertical_error_cm"] < 4.0
    assert svg.read_text().startswith("<svg") and len(csvp.read_text().splitlines()) == 3


def _write(path, obj):
    path.write_text(json.dumps(obj))
    return path


def test_validation_scenarios_share_nothing_with_the_held_out_set():
    from excavator_gym import scenarios as sc

    held = [s for s, h in sc.COMPARE_SCENARIOS if h]
    val = [s for s, h in sc.VALIDATION_SCENARIOS if h]
    assert val and not any(v == h for v in val for h in held)
    assert not {sc.name_of(v) for v in val} & {sc.name_of(h) for h in held}
    # The validation rows that are not held out are the paper's training grid, as in compare.
    assert [s for s, h in sc.VALIDATION_SCENARIOS if not h] == [s for s, h in sc.COMPARE_SCENARIOS if not h]


def test_directions_share_the_cells_out_evenly():
    cells, group = train_residual.direction_cells(96, 1, 6)
    assert cells.shape == (96, 1)
    assert np.bincount(cells.ravel(), minlength=6).tolist() == [16] * 6
    assert np.array_equal(group, cells[:, 0])  # one group per cell
    cells, group = train_residual.direction_cells(48, 2, 6)
    assert np.bincount(cells.ravel(), minlength=6).tolist() == [16] * 6
    assert len(set(group.tolist())) == 3 and all(len(set(r)) == 2 for r in cells.tolist())
    cells, group = train_residual.direction_cells(16, 6, 6)  # every direction on every cell
    assert all(sorted(r) == list(range(6)) for r in cells.tolist()) and not group.any()


def test_train_residual_with_one_cell_per_direction(server, tmp_path):
    scen = tmp_path / "train.json"
    scen.write_text(json.dumps(["free-0", "free-p30"]))
    out = tmp_path / "pol.npz"
    rc = train_residual.main([
        "--endpoint", server.endpoint, "--server-id", server.server_id, "--scenarios", str(scen),
        "--iterations", "4", "--directions", "8", "--cells-per-direction", "1", "--highpass", "", "--eval-seeds", "1", "--out", str(out),
    ])
    assert rc == 0
    pol = LinearPolicy.load(out)
    assert pol.meta["cells_per_direction"] == 1
    # Fixed seeds and no randomisation: the first updates find an improvement.
    assert pol.meta["best_iteration"] >= 1 and pol.meta["policy_score"] < pol.meta["baseline_score"]
    with pytest.raises(SystemExit):
        train_residual.main(["--endpoint", server.endpoint, "--server-id", server.server_id, "--scenarios", str(scen),
                             "--iterations", "1", "--cells-per-direction", "3", "--out", str(out)])


def test_highpass_inputs_keep_the_swing_and_drop_the_level(tmp_path):
    from excavator_gym.rl.policy import HighPass

    hp = HighPass([26], tau_s=0.5)
    t = np.arange(900) * 0.01
    o = np.zeros((900, 2, 37))
    o[:, :, 35] = np.minimum(t / 8.0, 1.0)[:, None]
    o[:, 0, 26] = 2.0 + 0.1 * np.sin(2 * np.pi * 4.0 * t)  # a level and a 4 Hz swing
    o[:, 1, 26] = 0.5 + 0.1 * np.sin(2 * np.pi * 4.0 * t)  # another level, the same swing
    out = np.array([hp(o[k]) for k in range(900)])[:, :, 0]
    assert np.all(out[0] == 0.0)  # an episode's first observation: no swing yet
    late = out[300:]
    assert np.allclose(late[:, 0], late[:, 1], atol=1e-9)  # the level is gone
    # The gain at 4 Hz is the filter's, (1 - z^-1) / (1 - (1 - alpha) z^-1) with alpha =
    # dt / tau (1.0076: a high-pass at 0.32 Hz passes the swing whole).
    z = np.exp(-1j * 2 * np.pi * 4.0 * 0.01)
    gain = abs((1 - z) / (1 - (1 - 0.02) * z))
    assert abs(late[:, 0].std() / (0.1 / np.sqrt(2)) - gain) < 1e-3
    # A new episode (progress back to 0) restarts the row.
    assert np.all(hp(o[0]) == 0.0)
    # Saved and loaded with the policy; the policy's output follows the swing.
    W = np.zeros((3, 37 + 1))
    W[0, 37] = 1.0
    p = LinearPolicy(W, np.zeros(38), np.ones(38), {}, highpass=[26], highpass_tau_s=0.5)
    p.save(tmp_path / "hp.npz")
    q = load_policy(str(tmp_path / "hp.npz"))
    assert q.highpass == (26,) and q.highpass_tau_s == 0.5 and q.obs_dim == 37
    a = np.array([q(o[k])[:, 0] for k in range(900)])
    assert np.allclose(a, np.clip(out, -1, 1), atol=1e-6)


def test_scenario_overrides_are_nested_for_the_server_and_never_merged_here():
    from excavator_gym import scenarios as sc

    over = {"line": {"incline_deg": 5.0}}
    assert sc.with_overrides(None, over) == over and sc.with_overrides("", over) == over
    assert sc.with_overrides("gravel-0", over) == {"preset": "gravel-0", **over}
    base = {"preset": "free-0", "line": {"length_m": 3.0}}
    assert sc.with_overrides(base, over) == {"preset": base, **over}
    assert sc.with_overrides(json.dumps(base), over) == {"preset": base, **over}
    assert base == {"preset": "free-0", "line": {"length_m": 3.0}}  # the base is not changed
    assert not hasattr(sc, "merge")
    # Names: the innermost name given, else the preset's.
    assert sc.name_of(sc.with_overrides(base, over)) == "free-0"
    assert sc.name_of(sc.with_overrides({"preset": "gravel-0", "name": "g"}, over)) == "g"
    assert sc.name_of({"line": {}}) == "custom" and sc.name_of(None) == "free-0"
