"""One module per CLI command (or family of commands).

Each module defines ``register(subparsers) -> None``, which adds its parser(s) with a one-line ``help``
and ``set_defaults(func=run)``, where ``run(args) -> int`` returns the exit code. Modules are
discovered automatically, so adding a command touches no shared file. Import heavy libraries (torch,
mujoco, transformers) inside ``run``: ``embody --help`` and the robot-side commands must start fast and
without torch.
"""
