"""An example plugin of mbrl-mujoco: a ridge-regression model (`ridge`) and a point-mass task (`point_mass`)."""
