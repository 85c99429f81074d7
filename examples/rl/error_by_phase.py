"""Where a policy's (and TDCSA-ISS's) vertical error lies: by phase of the stroke and by
frequency band during the stroke.

    python examples/rl/error_by_phase.py --policy out/residual_policy.npz [--scenarios validation|default] \
        [--endpoint tcp/127.0.0.1:7447] [--server-id ID]

For each scenario (seed 0), the baseline (B, the zero residual) and the policy (P): the RMS
vertical error (cm), the squared error of the start (0-2 s), the stroke (2-8 s) and the
stop and settle (8-9 s) as shares of the episode's mean square (cm^2; they add up to
RMS^2), and the power of the stroke's error in the bands 0-0.5, 0.5-1.5, 1.5-3, 3-6 and
6-50 Hz (fractions) with its mean (cm). The README's "Where TDCSA-ISS's error comes
from" quotes these.
"""

from __future__ import annotations

import argparse

import numpy as np

from excavator_gym import scenarios as sc
from excavator_gym.tools.cli import add_connection_args, connection_kwargs
from excavator_gym.rl.compare import paired_episodes
from excavator_gym.rl.policy import load_policy

PHASES = ((0, 200), (200, 800), (800, 900))  # control steps of 10 ms
BANDS = ((0.0, 0.5), (0.5, 1.5), (1.5, 3.0), (3.0, 6.0), (6.0, 51.0))  # Hz


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_connection_args(p)
    p.add_argument("--policy", default="zero")
    p.add_argument("--scenarios", choices=("validation", "default"), default="validation")
    a = p.parse_args()
    pol = load_policy(a.policy)
    scen = [s for s, _ in (sc.VALIDATION_SCENARIOS if a.scenarios == "validation" else sc.COMPARE_SCENARIOS)]
    base, learned = paired_episodes(pol, scen, [0] * len(scen), **connection_kwargs(a))
    print(f"{'scenario':22s} who  RMS cm | start stroke stop (cm^2) | stroke bands {' '.join(f'{lo:g}-{hi:g}' for lo, hi in BANDS)} Hz | stroke mean cm")
    for k, s in enumerate(scen):
        for who, e in (("B", base[k]), ("P", learned[k])):
            x = e.vertical_error_m * 100.0
            shares = [np.sum(x[lo:hi] ** 2) / len(x) for lo, hi in PHASES]
            y = x[200:800]
            f = np.fft.rfftfreq(len(y), 0.01)
            pw = np.abs(np.fft.rfft(y)) ** 2
            pw /= pw.sum()
            bands = [pw[(f >= lo) & (f < hi)].sum() for lo, hi in BANDS]
            print(f"{sc.name_of(s):22s} {who}   {np.sqrt(np.mean(x**2)):6.3f} | {' '.join(f'{v:5.3f}' for v in shares)} | {' '.join(f'{v:4.2f}' for v in bands)} | {y.mean():+.3f}")


if __name__ == "__main__":
    main()
