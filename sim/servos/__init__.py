"""Simulated Dynamixel servos: a byte-exact, stateful bus emulator on a pseudo-terminal.

In process::

    with SimulatedBus.from_servos([(1, "XM430-W350"), ...], protocol=2.0) as bus:
        bus.port                  # '/dev/pts/N', open it with dynamixel_sdk.PortHandler
        bus.goal_history(1)       # every Goal_Position servo 1 accepted
        bus.silence(3); bus.restore(3); bus.add_fault("crc:4@0-1")

    SimulatedBus.from_robot(load_robot("op3"), physics=True)

In its own process: ``start_process(robot="op3", wire_timing=True)`` (``.port``, ``.stop()``), or
``embody sim-servos --robot op3``. Modules: ``packets`` (framing, CRC, parsers), ``servo`` (one servo's
registers and motion), ``bus`` (instructions -> replies), ``server`` (pty + wire timing), ``faults``,
``physics`` (MuJoCo coupling), ``runner`` (process and CLI).
"""

from sim.servos.bus import Bus, BusConfigError, Reply
from sim.servos.faults import Fault, FaultSpecError, parse_faults
from sim.servos.runner import BusProcess, SimServosError, start_process
from sim.servos.server import SimulatedBus
from sim.servos.servo import Command, SimServo

__all__ = [
    "Bus", "BusConfigError", "BusProcess", "Command", "Fault", "FaultSpecError", "Reply", "SimServo",
    "SimServosError", "SimulatedBus", "parse_faults", "start_process",
]
