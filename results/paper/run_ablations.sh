#!/usr/bin/env bash
# Single-choice ablations of the faithful paper profile on the pendulum: the authors' choices with one of ours (or
# one group of ours) in its place. Each is a variant, a row of its own beside the faithful one. Resumable like any
# bench: rerunning skips what the store holds as done.
# Usage: results/paper/run_ablations.sh   (MBRL=path/to/mbrl-mujoco runs another install)
set -u
cd "$(git rev-parse --show-toplevel)"
MBRL=${MBRL:-mbrl-mujoco}
B="$MBRL bench --yes --profile paper --workers 1 --threads 1 --results results/paper/results.db --envs pendulum"
# (b) a random validation split instead of Keras' newest 10 %
$B --models det_nn,det_ensemble,anchored_ensemble --n-seeds 5 --set model.train.val_split=random
# (c) the deterministic NN: the task as before (Pendulum-v1, θ from atan2), the authors' model and training
$B --models det_nn --n-seeds 5 --set task_options.variant=gymnasium --set task_options.angle=atan2
# (d) the deterministic NN: our optimiser and restoring (a fresh Adam per fit, the best weights always)
$B --models det_nn --n-seeds 5 --set model.train.keep_optimizer=false --set model.train.restore_best=always
# (e) the deterministic NN: our initialisation and loss (Glorot uniform, the MSE summed over outputs)
$B --models det_nn --n-seeds 5 --set model.init=glorot_uniform --set model.loss_reduction=sum
# (f, g) the deterministic NN: each of (e)'s two alone
$B --models det_nn --n-seeds 5 --set model.init=glorot_uniform
$B --models det_nn --n-seeds 5 --set model.loss_reduction=sum
# (h) the ensemble: our initialisation (Glorot uniform)
$B --models det_ensemble --n-seeds 5 --set model.init=glorot_uniform
# (a) our GP normalisation and per-output lengthscales, a seed at a time
for seed in 0 1 2 3 4; do
    $B --models gp --seeds $seed --set model.gp_kernel=per_output --set model.gp_normalize=max_abs
done
