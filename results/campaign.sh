# Sourced by the campaign scripts under results/: one bench run on one core, then a commit of its store, so that
# nothing finished is lost when a campaign is interrupted. Rerunning a script resumes: bench skips what the store
# holds as done. MBRL=path/to/mbrl-mujoco runs another install (e.g. a frozen checkout's).
# `touch results/STOP` stops every campaign between two benches: the one running finishes its cell and commits it,
# and the script exits before starting another (remove the file to go on).
# DRY_RUN=1 lists the cells a script has left, each with its estimated work, and runs nothing.
MBRL=${MBRL:-mbrl-mujoco}
YES=$($MBRL bench --help | grep -q -- --yes && echo --yes)  # the campaigns' cells are long by design

bench_and_commit() {  # bench_and_commit STORE MESSAGE BENCH_ARGS...: commit the store if a cell ran
    local store=$1 message=$2 summary
    shift 2
    [ -e results/STOP ] && { echo "campaign: results/STOP exists, so no more benches"; exit 0; }
    if [ -n "${DRY_RUN:-}" ]; then
        $MBRL bench --dry-run --results "$store" "$@" | grep '^  '
        return 0
    fi
    # (the summary is kept and echoed, not tee'd to /dev/stderr: reopening a log file there truncates it)
    summary=$($MBRL bench $YES --workers 1 --threads 1 --results "$store" "$@")
    printf '%s\n' "$summary"
    grep -q "^bench: [1-9][0-9]* cells run" <<< "$summary" || return 0
    # A checkpoint committed at the end of a session (results/README.md) goes with its cell once that finishes.
    local paths=("$store")
    [ -n "$(git ls-tree -r --name-only HEAD -- "$store.checkpoints")" ] && paths+=("$store.checkpoints")
    for _ in 1 2 3 4 5; do
        git add -- "$store"  # (a new store too)
        git diff --quiet HEAD -- "$store" && return 0
        git commit -q -m "$message" -- "${paths[@]}" && return 0
        sleep 5  # another commit holds the index
    done
}
