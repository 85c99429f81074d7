#!/usr/bin/env bash
# The SB3 recipes' settings, chosen on the validation scenarios only (docs/python.md,
# "Choosing settings"): for each algorithm, each candidate (the recipe, then one change to
# it) trains for SCREEN_S seconds keeping the model that does best on VALIDATION_SCENARIOS;
# the candidate with the lowest validation score (policy RMS over TDCSA-ISS's on the same
# fixed episodes) wins; it trains again for FINAL_S seconds, and only that final model is
# measured on the held-out rows of `excavator-compare`.
#
#   examples/rl/select_sb3.sh [ppo|sac ...]     # both by default
#   ENDPOINT=tcp/127.0.0.1:7447 SERVER_ID=default FINAL_S=1200 OUT=out/select
#   SCREEN_S (default: PPO 300, SAC 600)
#
# Needs `excavator serve` at ENDPOINT and the [sb3] extra (`make test-sb3` makes .venv-sb3;
# BIN names its bin/). Prints one line per candidate and the final compare table.
set -euo pipefail
ENDPOINT=${ENDPOINT:-tcp/127.0.0.1:7447}
SERVER_ID=${SERVER_ID:-default}
FINAL_S=${FINAL_S:-1200}
OUT=${OUT:-out/select}
BIN=${BIN:-.venv-sb3/bin}
ALGOS=("$@")
[ ${#ALGOS[@]} -eq 0 ] && ALGOS=(ppo sac)
mkdir -p "$OUT"
conn=(--endpoint "$ENDPOINT" --server-id "$SERVER_ID")

# One change to each recipe, the setting most likely to matter within the budget:
# PPO's exploration noise (std 0.2 against the recipe's 0.3 of the residual's authority)
# and SAC's gradient steps per vector step (2 against the recipe's 1). The recipes are
# the winners of the run in docs/results.md (PPO kept std 0.3; SAC went from 2 gradient
# steps to 1), so a rerun screens the same pairs. SAC needs SCREEN_S=600: in 5 minutes
# neither candidate beat its own untrained policy.
candidates() {
  case "$1" in
    ppo) printf '%s\n' "recipe" "policy_kwargs.log_std_init=-1.6094" ;;
    sac) printf '%s\n' "recipe" "gradient_steps=2" ;;
  esac
}

score_of() { python3 -c 'import json,sys; print(json.loads(open(sys.argv[1]).read().strip().splitlines()[-1])["policy_score"])' "$1"; }

for algo in "${ALGOS[@]}"; do
  screen_s=${SCREEN_S:-$([ "$algo" = sac ] && echo 600 || echo 300)}
  best="" best_score=""
  k=0
  while IFS= read -r cand; do
    hp=()
    [ "$cand" != recipe ] && hp=(--hyperparams "$cand")
    log="$OUT/$algo-screen-$k.log"
    "$BIN/excavator-train-sb3" --algo "$algo" "${conn[@]}" --budget-s "$screen_s" \
      --out "$OUT/$algo-screen-$k.zip" "${hp[@]}" > "$log" 2> "$OUT/$algo-screen-$k.err"
    s=$(score_of "$log")
    echo "$algo candidate $k ($cand): validation score $s after ${screen_s} s"
    if [ -z "$best_score" ] || python3 -c "import sys; sys.exit(not float(sys.argv[1]) < float(sys.argv[2]))" "$s" "$best_score"; then
      best="$cand" best_score="$s"
    fi
    k=$((k + 1))
  done < <(candidates "$algo")
  echo "$algo chosen: $best (validation score $best_score)"
  hp=()
  [ "$best" != recipe ] && hp=(--hyperparams "$best")
  "$BIN/excavator-train-sb3" --algo "$algo" "${conn[@]}" --budget-s "$FINAL_S" \
    --out "$OUT/$algo-final.zip" "${hp[@]}" > "$OUT/$algo-final.log" 2> "$OUT/$algo-final.err"
  echo "$algo final: $(tail -1 "$OUT/$algo-final.log")"
  "$BIN/excavator-compare" "${conn[@]}" --policy "$OUT/$algo-final.zip" | tee "$OUT/$algo-final-compare.txt"
done
