"""``--port sim``: start the servo emulator for a robot and hand back its pty path.

The emulator runs as a separate process (``sim.servos.runner.start_process``, the same server as
``embody sim-servos``), as the design wants, so the streamer's timing is not disturbed by an emulator
sharing its interpreter. ``separate_process=False`` runs ``SimulatedBus`` in this process instead.
"""

from __future__ import annotations

import contextlib
import os
from dataclasses import dataclass

from embody.errors import EmbodyError


class SimulatorError(EmbodyError):
    """The emulator could not be started (exit 2)."""


@dataclass
class SimHandle:
    port: str
    process: object | None = None  # sim.servos.runner.BusProcess
    bus: object | None = None  # the in-process SimulatedBus, when used

    def close(self) -> None:
        if self.process is not None and self.port and not os.path.exists(self.port):
            # The port vanished (a fault): the emulator exits by itself and writes its record; let it
            # finish rather than kill it half-way.
            with contextlib.suppress(Exception):
                self.process.proc.wait(timeout=5)  # type: ignore[attr-defined]
        if self.process is not None:
            with contextlib.suppress(Exception):
                self.process.stop()  # type: ignore[attr-defined]
        if self.bus is not None:
            with contextlib.suppress(Exception):
                self.bus.stop()  # type: ignore[attr-defined]

    @property
    def realtime(self) -> str | None:
        """``"SCHED_FIFO priority N"`` when the emulator's server thread runs under it, else None."""
        return getattr(self.process, "realtime", None)

    def commands(self) -> list[dict]:
        """After close(): every write the servos received, from the emulator's side (needs ``record``)."""
        if self.process is not None:
            return self.process.commands()  # type: ignore[attr-defined]
        return []

    def __enter__(self) -> SimHandle:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def start_simulator(
    robot: str,
    *,
    baudrate: int | None = None,
    physics: bool = False,
    faults: str | None = None,
    wire_timing: bool = True,
    separate_process: bool = True,
    record: str | os.PathLike | None = None,
    realtime: bool | int = False,
    bus: str | None = None,
) -> SimHandle:
    """Start the emulator for ``robot`` (a name or YAML path; ``bus``: only that named bus of a robot
    on several adapters); close the returned handle when done.

    ``realtime`` (a priority, or True for the emulator's default) runs the emulator's server thread
    under SCHED_FIFO where permitted: the emulator asks for it itself before that thread starts, since
    Linux schedules per thread and a priority set on the process from outside reaches only its main
    thread. ``handle.realtime`` says whether it was granted (own process only)."""
    try:
        if separate_process:
            from sim.servos.runner import start_process

            proc = start_process(
                robot=str(robot),
                baud=baudrate,
                wire_timing=wire_timing,
                physics=physics,
                faults=faults,
                record=record,
                realtime=realtime,
                bus=bus,
            )
            return SimHandle(proc.port, process=proc)
        from embody.robot import load_robot
        from sim.servos.server import SimulatedBus

        spec = load_robot(robot)
        sb = SimulatedBus.from_robot(
            spec.on_bus(bus) if bus is not None else spec, baudrate=baudrate, physics=physics,
            wire_timing=wire_timing, faults=faults,
        )
        sb.start()
        return SimHandle(sb.port, bus=sb)
    except EmbodyError:
        raise
    except Exception as exc:  # noqa: BLE001 - any start-up failure is one line for the user
        raise SimulatorError(f"cannot start the servo emulator for {robot}: {exc}") from None


@dataclass
class SimGroup:
    """One emulator process per bus of a robot on several adapters (``--port sim`` for ``buses:``),
    as the real robot has one adapter per bus."""

    handles: dict[str, SimHandle]

    @property
    def ports(self) -> dict[str, str]:
        return {name: h.port for name, h in self.handles.items()}

    @property
    def realtime(self) -> str | None:
        """As :attr:`SimHandle.realtime`, when every bus's emulator got it (else None)."""
        granted = [h.realtime for h in self.handles.values()]
        return granted[0] if granted and all(granted) else None

    def close(self) -> None:
        for h in self.handles.values():
            h.close()

    def commands(self, bus: str) -> list[dict]:
        """After close(): the writes bus ``bus``'s servos received (needs ``record``)."""
        return self.handles[bus].commands()

    def __enter__(self) -> SimGroup:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def start_simulators(
    robot: str,
    buses: list[str],
    *,
    baudrate: int | None = None,
    faults: dict[str, str] | None = None,
    record: dict[str, str | os.PathLike] | None = None,
    **kwargs,
) -> SimGroup:
    """Start one emulator per named bus of ``robot`` (``faults``/``record`` by bus name); if one fails to
    start, the others are stopped before the error is raised."""
    group = SimGroup({})
    try:
        for name in buses:
            group.handles[name] = start_simulator(robot, baudrate=baudrate, bus=name,
                                                  faults=(faults or {}).get(name),
                                                  record=(record or {}).get(name), **kwargs)
    except BaseException:
        group.close()
        raise
    return group
