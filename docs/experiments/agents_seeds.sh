#!/bin/bash
# Seeded training runs of one configuration, then each run's checkpoints on the held-out tracks (docs/agents_robust.md).
#   docs/experiments/agents_seeds.sh CONF.yml OUT_ROOT CHECKPOINT_FREQ SEED [SEED ...]
# JOBS processes at a time (default 2: the machine has 2 shared cores), niced, one thread each; every command is
# logged to OUT_ROOT/seed<N>.log. The steps are the YAML's n_timesteps.
set -euo pipefail
conf=$1; root=$2; ck=$3; shift 3
mkdir -p "$root"
export OMP_NUM_THREADS=1 MPLBACKEND=Agg
IG=${IG:-.venv/bin/impact-gym}; PY=${PY:-.venv/bin/python}
one() {
  set -euo pipefail
  seed=$1; out="$root/seed$seed"
  cmd=(nice "$IG" train --algo ppo --seed "$seed" --out "$out" --conf-file "$conf" --eval-freq 0 \
       --checkpoint-freq "$ck" --keep-checkpoints --no-progress --no-tensorboard)
  { echo "# $(date -u +%FT%TZ) ${cmd[*]}"; "${cmd[@]}"
    echo "# $(date -u +%FT%TZ) nice $PY -m impact_gym.agents.seed_eval $out"
    nice "$PY" -m impact_gym.agents.seed_eval "$out"; echo "# $(date -u +%FT%TZ) done"; } > "$root/seed$seed.log" 2>&1
}
export -f one; export root conf ck IG PY
printf '%s\n' "$@" | xargs -P "${JOBS:-2}" -I{} bash -c 'one {}'
