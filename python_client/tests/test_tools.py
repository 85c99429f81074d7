"""compare, train_residual and the policy loader against a real server."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from excavator_gym import compare as cmp
from excavator_gym import train_residual
from excavator_gym.policy import LinearPolicy, load_policy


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


def test_train_residual_beats_the_baseline_on_its_training_scenario(server, tmp_path):
    scen = tmp_path / "train.json"
    scen.write_text(json.dumps(["free-0"]))
    out = tmp_path / "pol.npz"
    rc = train_residual.main([
        "--endpoint", server.endpoint, "--server-id", server.server_id, "--scenarios", str(scen),
        "--iterations", "6", "--directions", "6", "--top", "3", "--out", str(out),
    ])
    assert rc == 0
    pol = load_policy(str(out))
    assert pol.meta["policy_rms_cm"] < pol.meta["baseline_rms_cm"]
    # Checked independently by compare on the training scenario, fixed seeds.
    rows = cmp.compare(pol, [("free-0", False)], [0], endpoint=server.endpoint, server_id=[server.server_id])
    base, learned = rows
    assert learned["rms_vertical_error_cm"] < base["rms_vertical_error_cm"], (base, learned)


def test_compare_cli_json_and_plot(server, tmp_path):
    svg, csvp = tmp_path / "c.svg", tmp_path / "c.csv"
    out = subprocess.run(
        [sys.executable, "-m", "excavator_gym.compare", "--endpoint", server.endpoint, "--server-id", server.server_id, "--policy", "zero",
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
