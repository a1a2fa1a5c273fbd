"""Human motion (exp-map skeleton) -> robot joint trajectories within the servos' limits."""

import embody as _embody  # noqa: F401  (sets the headless MUJOCO_GL default before mujoco loads)
