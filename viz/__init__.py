"""Reports: tables, plots and rerun recordings (installed as mbrl_mujoco.viz)."""
