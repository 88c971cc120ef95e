#!/usr/bin/env bash
# The faithful paper-profile runs (the authors' choices on the paper's environments), one cell (or one seed of a
# long cell) at a time on one core, committing the store after every finished run (results/campaign.sh).
# Cheapest first over all tasks: the networks, then the GP a seed at a time, the oracle, and concrete dropout a seed
# at a time, so that an interrupted campaign leaves whole rows on every task.
# Usage: results/paper/run_faithful.sh [TASK ...]   (default: the four tasks of the paper's size on a CPU)
set -u
cd "$(git rev-parse --show-toplevel)"
. results/campaign.sh
TASKS=${*:-pendulum inverted_pendulum reacher inverted_double_pendulum}
run() {  # run ENV MODEL SEEDS
    bench_and_commit results/paper/results.db "results/paper: $1/$2 seeds $3 (faithful)" --profile paper \
        --envs "$1" --models "$2" --seeds "$3"
}
for env in $TASKS; do
    for model in det_nn det_ensemble anchored_ensemble; do run "$env" "$model" 0,1,2,3,4; done
done
for env in $TASKS; do
    for seed in 0 1 2 3 4; do run "$env" gp "$seed"; done
done
# The oracle's five seeds together (under an hour a task): bench counts a cell finished only for the same seeds, and
# the pendulum's oracle ran that way.
for env in $TASKS; do run "$env" oracle 0,1,2,3,4; done
for env in $TASKS; do
    for seed in 0 1 2 3 4; do run "$env" concrete_dropout "$seed"; done
done
