"""Dynamixel servos: control tables (``tables``), the bus driver over dynamixel-sdk (``bus``, ``port``,
``latency``), joint radians <-> ticks (``units``) and calibration files (``calibration``).

``tables`` is pure data and is shared with the emulator (``sim.servos``) and ``embody.robot``; nothing
here imports torch or MuJoCo, so a robot's small computer can run it. See docs/hardware.md.
"""
