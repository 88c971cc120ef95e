#!/usr/bin/env bash
# Issue 17's experiment: does a model's rank depend on the planner? Random shooting against PETS's CEM at equal
# model calls per step, on the pendulum and the inverted pendulum: every model (the probabilistic ensemble too)
# on the quick profile, the cheap ones (and the oracle) on the paper profile's pendulum. One bench at a time on
# one core, committing the store after each (results/campaign.sh), so an interrupted run resumes.
# Usage: results/planners/run.sh
set -u
cd "$(git rev-parse --show-toplevel)"
. results/campaign.sh
STORE=results/planners/results.db
# the probabilistic ensemble on the quick grid, beside the other models
bench_and_commit results/quick/results.db "results/quick: the probabilistic ensemble on the six tasks" \
    --profile quick --models prob_ensemble
for planner in random_shooting cem; do
    bench_and_commit $STORE "results/planners: quick profile, $planner" \
        --profile quick --planner $planner --envs pendulum,inverted_pendulum --models all
done
for model in det_nn det_ensemble anchored_ensemble prob_ensemble oracle; do
    for planner in random_shooting cem; do
        bench_and_commit $STORE "results/planners: paper pendulum $model, $planner" \
            --profile paper --planner $planner --envs pendulum --models $model
    done
done
