#!/usr/bin/env bash
# The faithful paper-profile runs of the hopper and the half cheetah, on the pybullet backend: pybullet-gym's own
# world, which the paper ran (README, "The walkers' world"). One cell, or one seed of a long cell, at a time on one
# core, committing the store after every finished run (results/campaign.sh). The NN and the GP a seed at a time
# first (under an hour and a half each, so that a session's stop loses little), then the oracle, whose mean
# normalises every other cell of the task (the aggregate over tasks, sample efficiency), also a seed at a time (its
# rollouts are a loop over sequences, so batching seeds saves next to nothing, and a stop loses one seed's episode,
# not five), then the ensembles, the anchored one and PETS's. Concrete dropout (about 1100 core-hours a task) is GPU
# work: benchmarks/gpu.sh.
# Two instances (e.g. one per task, or the same tasks twice) share the work: a bench skips a cell another is running.
# Usage: results/paper/run_walkers.sh [TASK ...]   (default: hopper half_cheetah)
set -u
cd "$(git rev-parse --show-toplevel)"
. results/campaign.sh
TASKS=${*:-hopper half_cheetah}
run() {  # run ENV MODEL SEEDS [BENCH_ARGS...]
    local env=$1 model=$2 seeds=$3
    shift 3
    bench_and_commit results/paper/results.db "results/paper: $env/$model seeds $seeds (faithful, pybullet)" \
        --profile paper --backend pybullet --envs "$env" --models "$model" --seeds "$seeds" "$@"
}
for env in $TASKS; do
    for seed in 0 1 2 3 4; do run "$env" det_nn "$seed"; done
done
for env in $TASKS; do
    for seed in 0 1 2 3 4; do run "$env" gp "$seed"; done
done
# The oracle does not learn: 10 planned episodes (and its random first) per seed are enough for its mean.
for env in $TASKS; do
    for seed in 0 1 2 3 4; do run "$env" oracle "$seed" --episodes 11; done
done
for env in $TASKS; do run "$env" det_ensemble 0,1,2,3,4; done
for env in $TASKS; do run "$env" anchored_ensemble 0,1,2,3,4; done
for env in $TASKS; do run "$env" prob_ensemble 0,1,2,3,4; done
