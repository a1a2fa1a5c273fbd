"""MuJoCo side of embody: robot models, validation, rendering; ``sim.servos`` is the bus emulator."""

import embody as _embody  # noqa: F401  (sets the headless MUJOCO_GL default before mujoco loads)
