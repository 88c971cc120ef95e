#!/usr/bin/env bash
# Single-choice ablations of the faithful paper profile on the pendulum: the authors' choices with one of ours (or
# one group of ours) in its place. Each is a variant, a row of its own beside the faithful one. One bench at a time
# on one core, committing the store after each (results/campaign.sh); rerunning skips what the store holds as done.
# Usage: results/paper/run_ablations.sh
set -u
cd "$(git rev-parse --show-toplevel)"
. results/campaign.sh
ablation() {  # ablation LABEL BENCH_ARGS...
    local label=$1
    shift
    bench_and_commit results/paper/results.db "results/paper: pendulum ablation, $label" --profile paper \
        --envs pendulum "$@"
}
ablation "a random validation split" --models det_nn,det_ensemble,anchored_ensemble --n-seeds 5 \
    --set model.train.val_split=random  # (b), instead of Keras' newest 10 %
ablation "the task as before" --models det_nn --n-seeds 5 \
    --set task_options.variant=gymnasium --set task_options.angle=atan2  # (c) Pendulum-v1, θ from atan2
ablation "our optimiser and restoring" --models det_nn --n-seeds 5 \
    --set model.train.keep_optimizer=false --set model.train.restore_best=always  # (d) a fresh Adam per fit
ablation "our initialisation and loss" --models det_nn --n-seeds 5 \
    --set model.init=glorot_uniform --set model.loss_reduction=sum  # (e) Glorot uniform, the MSE summed
ablation "our initialisation" --models det_nn --n-seeds 5 --set model.init=glorot_uniform  # (f, g): (e)'s two alone
ablation "our loss" --models det_nn --n-seeds 5 --set model.loss_reduction=sum
ablation "the ensemble's initialisation" --models det_ensemble --n-seeds 5 --set model.init=glorot_uniform  # (h)
for seed in 0 1 2 3 4; do  # (a) our GP normalisation and per-output lengthscales, a seed at a time
    ablation "our GP kernel and normalisation, seed $seed" --models gp --seeds $seed \
        --set model.gp_kernel=per_output --set model.gp_normalize=max_abs
done
for seed in 0 1 2 3 4; do  # (a1, a2): (a)'s two alone, our normalisation (about 19 min a seed), our kernels (33)
    ablation "our GP normalisation, seed $seed" --models gp --seeds $seed --set model.gp_normalize=max_abs
done
for seed in 0 1 2 3 4; do
    ablation "our GP kernel, seed $seed" --models gp --seeds $seed --set model.gp_kernel=per_output
done
ablation "one set of dropout masks per pass" --models concrete_dropout --n-seeds 5 \
    --set model.dropout_masks=per_pass  # (i) our masks: each MC pass one sampled network (about 1.5 core-hours)
for seed in 0 1 2 3 4; do  # (b) for concrete dropout, a seed at a time (about 1.3 core-hours each)
    ablation "a random validation split, concrete dropout seed $seed" --models concrete_dropout --seeds $seed \
        --set model.train.val_split=random
done
