#!/usr/bin/env bash
# Commit a store that running benches are writing, with the checkpoints it records, without stopping them: a
# session cut off mid-way (its machine shut down) keeps its commits but not its ignored files, so without this the
# runs in flight lose every episode since their last commit, and their checkpoints. The store is copied in one
# read transaction (its -wal file included, which a plain `git add` of the file would miss), then each checkpoint
# the copy records is taken as it is on disk (a bench writes a checkpoint before the store records it, and keeps it
# until the next but one is written, so the recorded files are there once the copy is made). The commit is built in
# a separate index and touches nothing else; the working files stay as the benches have them.
# A checkpoint over SNAPSHOT_MAX_MB (default 5) is left out and named: an ensemble's (15 MB of weights on a walker,
# a new one each episode) would grow the repository by a gigabyte over a campaign; without its file, a bench on a
# fresh checkout says the checkpoint is missing and starts that cell over.
# Usage: results/snapshot.sh STORE MESSAGE        e.g. every 30 minutes:
#   while sleep 1800; do results/snapshot.sh results/paper/results.db "results/paper: the runs in flight"; done
set -eu
cd "$(git rev-parse --show-toplevel)"
store=$1 message=$2 max_mb=${SNAPSHOT_MAX_MB:-5}
copy=$(mktemp) index=$(mktemp -u)
trap 'rm -f "$copy" "$index"' EXIT
# The names of the recorded checkpoints' files, one per line.
recorded=$(python3 - "$store" "$copy" <<'EOF'
import sqlite3, sys
with sqlite3.connect(f"file:{sys.argv[1]}?mode=ro", uri=True) as source, sqlite3.connect(sys.argv[2]) as copy:
    source.backup(copy)
    for name, episodes in copy.execute("SELECT name, episodes FROM checkpoints"):
        print(f"{name}.{episodes}.pt")
EOF
)
head=$(git rev-parse HEAD)
export GIT_INDEX_FILE=$index
git read-tree "$head"
git rm -r -q --cached --ignore-unmatch -- "$store.checkpoints"
git update-index --add --cacheinfo "100644,$(git hash-object -w "$copy"),$store"
for file in $recorded; do
    path=$store.checkpoints/$file
    [ -f "$path" ] || continue  # (a finished run's record stays, its file removed)
    if [ "$(stat -c %s "$path")" -gt $((max_mb * 1000000)) ]; then
        echo "snapshot: $path left out (over $max_mb MB)"
    else
        git update-index --add --cacheinfo "100644,$(git hash-object -w "$path"),$path"
    fi
done
tree=$(git write-tree)
[ "$tree" = "$(git rev-parse "$head^{tree}")" ] && { echo "snapshot: nothing new"; exit 0; }
commit=$(git commit-tree "$tree" -p "$head" -m "$message")
git update-ref -m "snapshot: $message" HEAD "$commit" "$head"  # (refused if another commit came in meanwhile)
unset GIT_INDEX_FILE
git reset -q -- "$store" "$store.checkpoints"  # the index's entries of these paths as the new commit has them
echo "snapshot: $(git log --oneline -1)"
