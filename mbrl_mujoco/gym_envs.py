"""Gymnasium registration of the six tasks as `mbrl_mujoco/<Name>-v0` (filled in by the tasks issue)."""


def register_all() -> None:
    """Register every task with gymnasium; idempotent."""
