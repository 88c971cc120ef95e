#!/usr/bin/env bash
# Concrete dropout on the hopper and the half cheetah, faithful (the pybullet backend), on one CUDA GPU: the walker
# cells results/paper/run_walkers.sh leaves out, about 1100 core-hours a task on a CPU and hours on a GPU
# (docs/results-paper.md, "The walkers' campaign"). A task's five seeds run together, and the store is committed
# after each task (results/campaign.sh); a stop resumes from the episode checkpoints.
# Usage: results/paper/run_walkers_gpu.sh [TASK ...]   (default: hopper half_cheetah)
set -u
cd "$(git rev-parse --show-toplevel)"
. results/campaign.sh
for env in ${*:-hopper half_cheetah}; do
    bench_and_commit results/paper/results.db "results/paper: $env/concrete_dropout seeds 0,1,2,3,4 (faithful, pybullet, cuda)" \
        --profile paper --backend pybullet --device cuda --envs "$env" --models concrete_dropout --seeds 0,1,2,3,4
done
