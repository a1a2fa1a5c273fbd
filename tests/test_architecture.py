"""The dependency rules of README's layout, checked on the source so they cannot silently rot.

- ``embody.motion`` and ``embody.robot`` import nothing of the project but the leaf ``embody.errors``
  (``embody.robot`` may also use the pure-data ``embody.servo.tables``, the config reader
  ``embody.yamlconf``, its sections ``embody.robot_settings``, ``embody.transmission`` and the calibration
  file format ``embody.servo.calibration``, which import no bus code);
- torch is imported only under ``embody.gesture`` and by ``embody.serve``/``embody.perform`` paths that
  generate; the robot side (retarget, validate, stream, servo, emulator) starts without it.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _project_imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found |= {f"{node.module}.{a.name}" for a in node.names}  # a name may be a submodule
    return {m for m in found if m.split(".")[0] in ("embody", "retarget", "sim")}


def _outside(imports: set[str], allowed: set[str]) -> set[str]:
    return {m for m in imports if not any(m == a or m.startswith(a + ".") for a in allowed)}


def _files(*parts: str) -> list[Path]:
    base = REPO.joinpath(*parts)
    return [base] if base.suffix == ".py" else sorted(base.rglob("*.py"))


def test_motion_imports_only_itself_and_errors():
    for f in _files("embody", "motion"):
        bad = _outside(_project_imports(f), {"embody.motion", "embody.errors"})
        assert not bad, f"{f.relative_to(REPO)} imports {sorted(bad)}"


def test_robot_imports_only_errors_and_servo_tables():
    allowed = {"embody.errors", "embody.servo.tables", "embody.servo.calibration", "embody.yamlconf",
               "embody.robot_settings", "embody.transmission"}
    bad = _outside(_project_imports(REPO / "embody" / "robot.py"), allowed)
    assert not bad, f"embody/robot.py imports {sorted(bad)}"


def test_robot_helpers_import_no_bus_code():
    leaves = {"embody.errors", "embody.yamlconf", "embody.servo.tables", "embody.transmission"}
    for rel in ("robot_settings.py", "transmission.py", "yamlconf.py", "servo/calibration.py"):
        f = REPO / "embody" / rel
        tree = ast.parse(f.read_text())
        top = {n.module for n in tree.body if isinstance(n, ast.ImportFrom) and n.module}
        top |= {a.name for n in tree.body if isinstance(n, ast.Import) for a in n.names}
        bad = {m for m in top if m.split(".")[0] in ("embody", "sim", "retarget", "dynamixel_sdk")} - leaves
        assert not bad, f"embody/{rel} imports {sorted(bad)} at module level"


def test_servo_tables_are_a_leaf():
    assert _project_imports(REPO / "embody" / "servo" / "tables.py") == set()


def test_torch_is_imported_only_by_the_model_side():
    model_side = ("embody/gesture/", "embody/serve", "embody/perform.py", "embody/demo", "embody/commands/")
    for f in _files("embody") + _files("retarget") + _files("sim"):
        rel = f.relative_to(REPO).as_posix()
        if rel.startswith(model_side):
            continue
        tree = ast.parse(f.read_text())
        for node in ast.walk(tree):
            names = (
                [a.name for a in node.names]
                if isinstance(node, ast.Import)
                else [node.module or ""]
                if isinstance(node, ast.ImportFrom)
                else []
            )
            assert not any(n.split(".")[0] == "torch" for n in names), f"{rel} imports torch"


def test_robot_side_starts_without_torch():
    """One fresh interpreter (what is imported is per process) for the robot side, including the robot
    side of ``embody perform`` (its orchestrator, the model server's client, the command), which imports
    the model only to generate locally."""
    code = (
        "import sys\n"
        "import embody.cli, embody.motion, embody.robot, embody.trajectory\n"
        "import retarget, sim.validate, sim.render, embody.stream, embody.servo.bus, sim.servos\n"
        "import embody.avatar.vmc\n"
        "import embody.perform, embody.serve.client, embody.commands.perform\n"
        "embody.cli.build_parser()\n"
        "bad = [m for m in ('torch', 'transformers') if m in sys.modules]\n"
        "print(bad); raise SystemExit(1 if bad else 0)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
