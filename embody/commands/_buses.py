"""Where a robot's servos are, from the command line: one ``--port`` for a one-bus robot, one
``--port NAME=DEVICE`` per bus for a robot on several adapters (``buses:`` in its YAML; a bus not named
keeps its YAML ``port:``), or ``--port sim`` for one emulator per bus. ``--faults`` likewise takes
``NAME=SPEC`` per bus on such a robot. Shared by stream, exercise, perform and calibrate."""

from __future__ import annotations

from dataclasses import dataclass

from embody.errors import UsageError


@dataclass(frozen=True)
class Target:
    """The resolved ``--port``: the emulator, one device, or a device per bus."""

    sim: bool
    port: str | None = None  # one-bus robot on a device
    ports: dict[str, str] | None = None  # robot with buses: bus name -> device

    def describe(self) -> str | dict[str, str]:
        """What the telemetry header records as ``port``."""
        return self.ports if self.ports is not None else (self.port or "")

    def text(self) -> str:
        """For messages: ``DEVICE``, ``sim`` or ``upper=DEVICE, legs=DEVICE``."""
        if self.ports is not None:
            return ", ".join(f"{k}={v}" for k, v in self.ports.items())
        return self.port or "sim"


PORT_HELP = ("serial device (/dev/ttyUSB0) or 'sim' for the emulator; a robot with several buses: "
             "--port NAME=DEVICE per bus (default: each bus's YAML port), or 'sim' (one emulator per bus)")
FAULTS_HELP = ("with --port sim: emulator fault spec (docs/servos.md); several buses: --faults NAME=SPEC "
               "per bus")


def parse_ports(robot, values: list[str] | str | None, default: str | None = None) -> Target:
    """``values`` as given (repeated ``--port``); ``default`` when none was given (a one-bus robot: its
    YAML port when ``default`` is None too)."""
    if isinstance(values, str):
        values = [values]
    values = list(values or ([] if default is None else [default]))
    if values == ["sim"]:
        return Target(sim=True)
    if "sim" in values:
        raise UsageError("--port sim stands alone (it starts one emulator per bus)")
    if not robot.buses:
        if len(values) > 1 or any("=" in v for v in values):
            raise UsageError(f"robot {robot.name} has one bus: give one --port DEVICE (or sim)")
        return Target(sim=False, port=values[0] if values else robot.bus.port)
    names = ", ".join(robot.buses)
    ports = {name: b.port for name, b in robot.buses.items()}
    given: set[str] = set()
    for v in values:
        name, sep, device = v.partition("=")
        if not sep or not device:
            raise UsageError(f"--port {v}: robot {robot.name} has {len(robot.buses)} buses ({names}): give "
                             "--port NAME=DEVICE per bus, or --port sim")
        if name not in robot.buses:
            raise UsageError(f"--port {v}: no bus named {name} (robot {robot.name} has {names})")
        if name in given:
            raise UsageError(f"--port: bus {name} given twice")
        given.add(name)
        ports[name] = device
    used = _used_buses(robot)
    missing = [n for n in used if not ports.get(n)]
    if missing:
        raise UsageError(f"bus {missing[0]} has no port: in {robot.path.name}: "
                         f"give --port {missing[0]}=DEVICE")
    devices = [ports[n] for n in used]
    for n in used:
        if devices.count(ports[n]) > 1:
            raise UsageError(f"--port: {ports[n]} named for more than one bus (each bus is its own adapter)")
    return Target(sim=False, ports={n: ports[n] for n in used})


def parse_faults(robot, values: list[str] | str | None) -> str | dict[str, str] | None:
    """One emulator's fault spec (one-bus robot), or a spec per bus name (``NAME=SPEC``)."""
    if isinstance(values, str):
        values = [values]
    if not values:
        return None
    if not robot.buses:
        return ",".join(values)
    out: dict[str, str] = {}
    for v in values:
        name, sep, spec = v.partition("=")
        if not sep or name not in robot.buses or not spec:
            raise UsageError(f"--faults {v}: robot {robot.name} has buses {', '.join(robot.buses)}: give "
                             "--faults NAME=SPEC for the bus whose emulator it scripts")
        out[name] = f"{out[name]},{spec}" if name in out else spec
    return out


def _used_buses(robot) -> list[str]:
    return [name for name in robot.buses if any(j.bus == name for j in robot.joints)]


def start_emulators(robot, robot_arg: str, *, baudrate: int | None = None, physics: bool = False,
                    faults: str | dict[str, str] | None = None, record=None,
                    realtime: bool | int = False):
    """``--port sim``: the emulator of a one-bus robot, or one per bus (``embody.stream.simport``);
    returns the handle and the sink's ``port``/``ports``."""
    from embody.stream.simport import start_simulator, start_simulators

    if not robot.buses:
        sim = start_simulator(robot_arg, baudrate=baudrate, physics=physics, faults=faults, record=record,
                              realtime=realtime)
        return sim, Target(sim=True, port=sim.port)
    if physics:
        raise UsageError(f"--physics simulates the whole robot in one emulator: not available for "
                         f"{robot.name}, whose servos are on {len(robot.buses)} buses")
    group = start_simulators(robot_arg, _used_buses(robot), baudrate=baudrate, faults=faults, record=record,
                             realtime=realtime)
    return group, Target(sim=True, ports=group.ports)


def check_target(robot, target: Target, baudrate: int | None = None) -> None:
    """Before a slow step (validation, generation): every bus's port opens and its servos answer with
    their models (``embody.servo.bus.check_bus``, one bus at a time), so a wrong port fails at once."""
    from embody.servo.bus import check_bus

    if target.sim:
        return
    if target.ports is None:
        check_bus(robot, target.port, baudrate)
        return
    for name, port in target.ports.items():
        try:
            check_bus(robot.on_bus(name), port, baudrate)
        except Exception as exc:
            raise type(exc)(f"bus {name} ({port}): {exc}") from None
