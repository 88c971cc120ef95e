"""Planners over seeds × sequences (random shooting, CEM, plugins), and the exploration policies."""

from mbrl_mujoco.planning.base import Planner, planner_class, planner_names

__all__ = ["Planner", "planner_class", "planner_names"]
