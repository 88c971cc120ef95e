#!/usr/bin/env bash
# Stop the benches that write STORE from this checkout now, each between two episodes, and commit what they stored,
# so that the next session resumes them (results/README.md, "To stop them now"). It touches results/STOP first, so
# that no campaign script starts another bench; then sends SIGTERM to one bench at a time and waits for it to exit
# (it marks its cell interrupted, keeps its checkpoint and closes the store: the last to close turns the store back
# to a plain journal, which two closing at once would not); then commits the store and the checkpoints it records
# with results/snapshot.sh (those over SNAPSHOT_MAX_MB left out). Benches of other checkouts are left alone.
# Remove results/STOP before the next start.
# Usage: results/stop.sh STORE MESSAGE    (STORE as the benches were given it, e.g. results/paper/results.db)
set -eu
top=$(git rev-parse --show-toplevel)
cd "$top"
store=$1 message=$2

benches() {  # the pids of this checkout's benches with `--results STORE`
    local proc
    for proc in /proc/[0-9]*; do
        [ "$(readlink "$proc/cwd" 2>/dev/null)" = "$top" ] || continue
        tr '\0' ' ' 2>/dev/null < "$proc/cmdline" | grep -q -- "[m]brl-mujoco bench .*--results $store " \
            && echo "${proc#/proc/}"
    done
    return 0
}
alive() { [ -n "$(tr -d '\0' 2>/dev/null < "/proc/$1/cmdline")" ]; }  # (a zombie's command line is empty)

touch results/STOP
for pid in $(benches); do
    kill -TERM "$pid" 2>/dev/null || continue  # (gone meanwhile)
    while alive "$pid"; do sleep 1; done
    echo "stop: bench $pid stopped"
done
results/snapshot.sh "$store" "$message"
