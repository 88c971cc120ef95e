"""The authors' option values, written out for the model and training tests independently of `profiles`, so that a
profile that drifts from them is caught."""

NN_MODELS = ("det_nn", "det_ensemble", "anchored_ensemble", "concrete_dropout", "prob_ensemble")

AUTHORS_TRAIN = dict(val_split="newest", keep_optimizer=True, restore_best="early_stop", member_order="own")
"""Every TrainConfig option at the authors' (Keras) value."""
AUTHORS_MODEL = {
    "det_nn": dict(init="he_normal", loss_reduction="mean"),
    "det_ensemble": dict(init="he_normal", loss_reduction="mean"),
    "anchored_ensemble": dict(loss_reduction="mean", anchor_lambda="per_output", anchor_init="separate",
                              output_bias=False, regularizer_n="capacity"),
    "concrete_dropout": dict(regularizer_n="capacity", dropout_masks="per_row"),
    "prob_ensemble": {},  # not the authors' model: only their training (AUTHORS_TRAIN) applies
}
"""Per model, the ModelConfig options at the authors' values."""
