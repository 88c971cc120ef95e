#!/usr/bin/env bash
# Issue 17's experiment: does a model's rank depend on the planner? Random shooting against PETS's CEM at equal
# model calls per step, on the pendulum and the inverted pendulum: every model (the probabilistic ensemble too)
# on the quick profile, the cheap ones (and the oracle) on the paper profile's pendulum. One bench at a time on
# one core, committing the store after each, so an interrupted run resumes (bench skips what is done).
# Usage: results/planners/run.sh   (MBRL=path/to/mbrl-mujoco runs another install)
set -u
cd "$(git rev-parse --show-toplevel)"
MBRL=${MBRL:-mbrl-mujoco}
STORE=results/planners/results.db
commit() {  # commit PATH MESSAGE: the store, if it changed
    for _ in 1 2 3 4 5; do
        git add -- "$1" && git diff --cached --quiet -- "$1" && return 0
        git commit -q -m "$2" -- "$1" && return 0
        sleep 5  # another commit holds the index
    done
}
B="$MBRL bench --yes --workers 1 --threads 1"
# the probabilistic ensemble on the quick grid, beside the other models
$B --profile quick --results results/quick/results.db --models prob_ensemble
commit results/quick/results.db "results/quick: the probabilistic ensemble on the six tasks"
for planner in random_shooting cem; do
    $B --profile quick --planner $planner --envs pendulum,inverted_pendulum --models all --results $STORE
    commit $STORE "results/planners: quick profile, $planner"
done
for model in det_nn det_ensemble anchored_ensemble prob_ensemble oracle; do
    for planner in random_shooting cem; do
        $B --profile paper --planner $planner --envs pendulum --models $model --results $STORE
        commit $STORE "results/planners: paper pendulum $model, $planner"
    done
done
