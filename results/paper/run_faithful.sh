#!/usr/bin/env bash
# The faithful paper-profile runs (the authors' choices on the paper's environments), one cell (or one seed of a
# long cell) at a time on one core, committing the store after every finished run so that nothing finished is lost.
# Cheapest first over all tasks: the networks, then the GP a seed at a time, the oracle, and concrete dropout a seed
# at a time, so that an interrupted campaign leaves whole rows on every task. Rerunning resumes: bench skips what the store holds
# as done.
# Usage: results/paper/run_faithful.sh [TASK ...]   (default: the four tasks of the paper's size on a CPU);
# MBRL=path/to/mbrl-mujoco runs another install (e.g. a frozen checkout's).
set -u
cd "$(git rev-parse --show-toplevel)"
MBRL=${MBRL:-mbrl-mujoco}
TASKS=${*:-pendulum inverted_pendulum reacher inverted_double_pendulum}
STORE=results/paper/results.db
YES=$($MBRL bench --help | grep -q -- --yes && echo --yes)  # the campaign's cells are long by design
run() {  # run ENV MODEL SEEDS: one bench run, then commit the store if a cell ran (opening alone rewrites its header)
    # (its summary is kept and echoed, not tee'd to /dev/stderr: reopening a log file there truncates it)
    local summary
    summary=$($MBRL bench $YES --profile paper --workers 1 --threads 1 --results "$STORE" --envs "$1" --models "$2" \
        --seeds "$3")
    printf '%s\n' "$summary"
    grep -q "^bench: [1-9][0-9]* cells run" <<< "$summary" || return 0
    # A checkpoint committed at the end of a session (results/README.md) goes with its cell once that finishes.
    local paths=("$STORE")
    [ -n "$(git ls-tree -r --name-only HEAD -- "$STORE.checkpoints")" ] && paths+=("$STORE.checkpoints")
    for _ in 1 2 3 4 5; do
        git diff --quiet -- "$STORE" && return 0
        git commit -q -m "results/paper: $1/$2 seeds $3 (faithful)" -- "${paths[@]}" && return 0
        sleep 5  # another commit holds the index
    done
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
