"""The names the command line offers as choices and in its help, importable without torch, mujoco or numpy.

`mbrl-mujoco --help` and argument parsing import only this and the standard library, so they take a fraction of a
second; the registries that hold the classes take their names from here, and `tests/test_cli_startup.py` checks
that the two agree.
"""

MODEL_NAMES = ("det_nn", "det_ensemble", "concrete_dropout", "anchored_ensemble", "prob_ensemble", "gp", "oracle")
"""The built-in models, in the paper's order (`mbrl_mujoco.models.MODELS` holds their classes)."""
MODEL_ENTRY_POINTS = "mbrl_mujoco.models"
"""The entry-point group through which a package adds its own models (name = "module:Class")."""

BACKENDS = ("mujoco", "pybullet")
"""The simulator backends (`mbrl_mujoco.sim.SIMULATORS` holds their classes)."""

VARIANTS = ("ours",)
"""Named bundles of settings, `--variant NAME`. `ours`: every one of the authors' choices back to our earlier
reading (the dataclass or task-constructor default), on the gymnasium variants of the tasks, which reproduces the
results stored before the authors' choices and environments became the profiles' defaults
(`mbrl_mujoco.profiles.variant_settings`)."""
