"""``embody perform`` on a robot with two buses: ``--port sim`` starts one emulator process per bus and
the validated trajectory streams to both; ``--trajectory-out`` leaves a verdict beside the file, so it
streams again without validating."""

from __future__ import annotations

import json

import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("transformers")
pytest.importorskip("sim.servos.runner")

from serve_toy import cached_checkpoint, speech_clip  # noqa: E402
from test_stream_buses_cli import two_bus_op3  # noqa: E402

from embody.cli import main  # noqa: E402


@pytest.mark.slow  # generation, validation and a real-time stream to two emulator processes
def test_perform_streams_to_one_emulator_per_bus(tmp_path_factory, tmp_path, capsys, request):
    paths = cached_checkpoint(tmp_path_factory)
    wav, tsv = speech_clip(tmp_path, 2.0)
    robot = two_bus_op3(tmp_path)
    tel, traj = tmp_path / "t.jsonl", tmp_path / "traj.npz"
    code = main(["perform", str(wav), "--transcript", str(tsv), "--robot", str(robot),
                 "--checkpoint", str(paths["calm"]), "--port", "sim", "--telemetry", str(tel),
                 "--trajectory-out", str(traj),
                 "--device", "cpu", "--audio-model", str(paths["audio_model"]),
                 "--text-model", str(paths["text_model"]), "--sampler", "ddim", "--steps", "3", "--no-audio"])
    err = capsys.readouterr().err
    assert code == 0, err
    assert "stream completed" in err
    lines = [json.loads(x) for x in tel.read_text().splitlines()]
    assert set(lines[0]["header"]["port"]) == {"upper", "legs"}
    assert not lines[-1]["summary"]["aborted"] and sum("tick" in x for x in lines) >= 60
    # the saved trajectory carries perform's verdict: it streams without `embody validate` (to both buses
    # in this process, on a simulated clock from here on: the real-time stream was perform's above)
    assert (tmp_path / "traj.verdict.json").exists()
    loopback = request.getfixturevalue("loopback")
    for bus in ("upper", "legs"):
        loopback.start(robot, bus=bus)
    ports = [f"--port={bus}={loopback.port_of(bus)}" for bus in ("upper", "legs")]
    assert main(["stream", str(traj), "--robot", str(robot), *ports, "--no-soft-start"]) == 0, \
        capsys.readouterr().err
    assert "stream completed" in capsys.readouterr().out
    assert all(loopback.commands(bus) for bus in ("upper", "legs"))
    assert main(["perform", str(wav), "--transcript", str(tsv), "--robot", str(robot),
                 "--checkpoint", str(paths["calm"]), "--port", "arms=/dev/ttyUSB7"]) == 2
    assert "no bus named arms" in capsys.readouterr().err
