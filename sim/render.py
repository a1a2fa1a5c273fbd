"""Render a validation replay: offscreen h264 mp4 (speech muxed in), or MuJoCo's interactive viewer.

Offscreen rendering works on a machine without display or GPU: ``MUJOCO_GL=egl`` (Mesa llvmpipe) is
defaulted by ``embody``; set ``MUJOCO_GL=osmesa`` where EGL is missing. Shadows and reflections are
off and the collision primitives are drawn, which keeps 640x360 well above real time on a CPU. The
optional avatar is the source human motion (BVH or motion npz), drawn as capsules beside the robot,
scaled to its height, so people can compare what was generated with what the robot does.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from embody.errors import EmbodyError, UsageError
from sim.replay import Replay


class RenderError(EmbodyError):
    """Rendering could not run (no GL, no ffmpeg, bad avatar file): exit 2."""


@dataclass
class Avatar:
    """Bone segments per video frame, in MuJoCo's Z-up world (metres), already placed beside the robot."""

    starts: np.ndarray  # (F, B, 3)
    ends: np.ndarray  # (F, B, 3)


ROBOT_RGBA = (0.30, 0.32, 0.36, 1.0)
AVATAR_RGBA = np.array([0.90, 0.45, 0.20, 1.0], dtype=np.float32)


def load_avatar(path: str | Path, fps: float, n_frames: int) -> Avatar:
    """Source motion as bones resampled to the video's frames (nearest frame in time)."""
    from embody.motion import forward_kinematics, load_motion

    motion = load_motion(path)
    pos, _ = forward_kinematics(motion)  # (T, J, 3), Y up
    parents = np.asarray(motion.skeleton.parents)
    bones = np.array([(p, j) for j, p in enumerate(parents) if p >= 0])
    if len(bones) == 0:
        raise RenderError(f"{path}: the skeleton has no bones to draw")
    # BVH (x left, y up, z forward) -> MuJoCo (x forward, y left, z up): a rotation, no mirroring.
    zup = pos[..., [2, 0, 1]]
    t = np.minimum(np.round(np.arange(n_frames) / fps * motion.fps).astype(int), len(zup) - 1)
    zup = zup[t]
    # Fingers and other short bones cost as much to draw as limbs and are invisible at this size.
    length = np.linalg.norm(zup[0, bones[:, 1]] - zup[0, bones[:, 0]], axis=1)
    height = float(np.ptp(zup[0, :, 2])) or 1.0
    bones = bones[length >= 0.035 * height]
    return Avatar(starts=zup[:, bones[:, 0]], ends=zup[:, bones[:, 1]])


def _place_avatar(avatar: Avatar, model: mujoco.MjModel, data: mujoco.MjData, replay: Replay) -> Avatar:
    """Scale the avatar to the robot's height and stand it beside the robot (to its right)."""
    robot_top = float(data.xpos[1:, 2].max())
    robot_y = data.xpos[1:, 1]
    pts = np.concatenate([avatar.starts[0], avatar.ends[0]])
    human_h = float(pts[:, 2].max() - pts[:, 2].min()) or 1.0
    floor = 0.0 if replay.sim.floating else float(data.xpos[1:, 2].min())
    scale = max(robot_top - floor, 0.1) / human_h
    ground = pts[:, 2].min()
    root_xy = pts[:, :2].mean(axis=0)
    gap = (robot_y.max() - robot_y.min()) * 0.5 + 0.25 * (robot_top - floor)
    offset = np.array([0.0, -(robot_y.max() - robot_y.min()) / 2 - gap, floor])

    def tf(p: np.ndarray) -> np.ndarray:
        q = p.copy()
        q[..., :2] -= root_xy
        q[..., 2] -= ground
        return q * scale + offset

    return Avatar(starts=tf(avatar.starts), ends=tf(avatar.ends))


def _camera(replay: Replay, data: mujoco.MjData, avatar: Avatar | None) -> mujoco.MjvCamera:
    """A free camera in front of the robot framing its upper body (and the avatar when drawn)."""
    cfg = replay.sim.spec.validation.camera
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    top, bottom, centre = _extent(replay.sim.model, data)
    height = max(top - bottom, 0.1)
    lookat = np.array([centre[0], centre[1], bottom + 0.72 * height])
    span = height * 0.62  # the upper body, with room for raised arms
    if avatar is not None:
        ay = float(np.mean(avatar.starts[0][:, 1]))
        lookat[1] = (lookat[1] + ay) / 2
        span = max(span, abs(ay - centre[1]) * 1.25)
    cam.lookat[:] = lookat
    cam.distance = cfg.distance_scale * span * 2.0
    cam.azimuth = cfg.azimuth  # default 180: looking along -x, at the front of an x-forward robot
    cam.elevation = cfg.elevation
    return cam


def _extent(model: mujoco.MjModel, data: mujoco.MjData) -> tuple[float, float, np.ndarray]:
    """Top and bottom (z) of the robot's geoms by bounding sphere, and the centre of its bodies."""
    robot = [g for g in range(model.ngeom)
             if model.geom_bodyid[g] != 0 and int(model.geom_type[g]) != int(mujoco.mjtGeom.mjGEOM_PLANE)]
    if not robot:
        xyz = data.xpos[1:]
        return float(xyz[:, 2].max()), float(xyz[:, 2].min()), xyz.mean(axis=0)
    z = data.geom_xpos[robot, 2]
    r = model.geom_rbound[robot]
    return float((z + r).max()), float((z - r).min()), data.xpos[1:].mean(axis=0)


def _draw_avatar(scene: mujoco.MjvScene, avatar: Avatar, frame: int, radius: float) -> None:
    for a, b in zip(avatar.starts[frame], avatar.ends[frame], strict=True):
        if scene.ngeom >= scene.maxgeom:
            return
        if np.linalg.norm(b - a) < 1e-6:
            continue
        g = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), np.eye(3).ravel(),
                            AVATAR_RGBA)
        mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_CAPSULE, radius, a, b)
        scene.ngeom += 1


def _scene_option() -> mujoco.MjvOption:
    opt = mujoco.MjvOption()
    for group in range(6):
        opt.geomgroup[group] = 1 if group in (0, 1, 2, 3) else 0
    return opt


def _visual_model(replay: Replay) -> mujoco.MjModel:
    """The replay's model with lights added (same qpos layout, so the replay's states apply)."""
    from sim.model import build

    model = build(replay.sim.spec, visual=True).model
    if model.nq != replay.sim.model.nq:  # pragma: no cover  (only if the MJCF changed underneath)
        return replay.sim.model
    return model


def frames(replay: Replay, width: int = 640, height: int = 360, avatar: Avatar | None = None):
    """Yield one RGB frame (H, W, 3) uint8 per trajectory frame."""
    model = _visual_model(replay)
    model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), width)
    model.vis.global_.offheight = max(int(model.vis.global_.offheight), height)
    model.vis.quality.shadowsize = 0
    model.vis.quality.numslices = 12  # capsule tessellation: plenty at 640x360, a third of the triangles
    model.vis.quality.numstacks = 6
    data = mujoco.MjData(model)
    data.qpos[:] = replay.qpos[0]
    mujoco.mj_forward(model, data)
    if avatar is not None:
        avatar = _place_avatar(avatar, model, data, replay)
    cam = _camera(replay, data, avatar)
    opt = _scene_option()
    radius = 0.012 * max(float(data.xpos[1:, 2].max()) - (0.0 if replay.sim.floating else
                                                          float(data.xpos[1:, 2].min())), 0.1) / 0.5
    try:
        renderer = mujoco.Renderer(model, height=height, width=width)
    except Exception as exc:  # noqa: BLE001  (GL errors come as several types)
        raise RenderError(
            f"offscreen rendering failed with MUJOCO_GL={os.environ.get('MUJOCO_GL', '')!r} ({exc}); "
            "install Mesa's EGL (libegl1 libgl1-mesa-dri) or set MUJOCO_GL=osmesa with libosmesa6"
        ) from None
    try:
        scn = renderer.scene
        scn.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        scn.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        scn.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = 0
        for k in range(replay.n_frames):
            data.qpos[:] = replay.qpos[k]
            mujoco.mj_kinematics(model, data)
            renderer.update_scene(data, camera=cam, scene_option=opt)
            if avatar is not None:
                _draw_avatar(renderer.scene, avatar, k, radius)
            yield renderer.render()
    finally:
        renderer.close()


def render_video(
    replay: Replay, out: str | Path, *, width: int = 640, height: int = 360, audio: str | Path | None = None,
    avatar: Avatar | None = None,
) -> Path:
    """Write the replay as an h264 mp4 at the trajectory's fps, muxing ``audio`` (AAC) when given."""
    import imageio_ffmpeg

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if audio is not None and not Path(audio).is_file():
        raise UsageError(f"{audio}: no such audio file")
    writer = imageio_ffmpeg.write_frames(
        str(out), (width, height), fps=replay.fps, codec="libx264", pix_fmt_out="yuv420p", quality=None,
        bitrate=None, macro_block_size=2, ffmpeg_log_level="error",
        output_params=["-crf", "23", "-preset", "veryfast"] + (["-shortest"] if audio else []),
        audio_path=str(audio) if audio else None, audio_codec="aac" if audio else None,
    )
    writer.send(None)
    try:
        for rgb in frames(replay, width, height, avatar):
            writer.send(np.ascontiguousarray(rgb))
    finally:
        writer.close()
    return out


def view(replay: Replay, avatar: Avatar | None = None) -> None:
    """Play the replay in MuJoCo's interactive viewer (needs a display)."""
    if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
        raise UsageError("--view needs a display (DISPLAY is not set); use --render OUT.mp4 instead")
    import time

    import mujoco.viewer

    model = replay.sim.model
    data = mujoco.MjData(model)
    data.qpos[:] = replay.qpos[0]
    mujoco.mj_forward(model, data)
    if avatar is not None:
        avatar = _place_avatar(avatar, model, data, replay)
    with mujoco.viewer.launch_passive(model, data) as v:
        while v.is_running():
            for k in range(replay.n_frames):
                if not v.is_running():
                    break
                t0 = time.perf_counter()
                data.qpos[:] = replay.qpos[k]
                mujoco.mj_forward(model, data)
                if avatar is not None:
                    with v.lock():
                        v.user_scn.ngeom = 0
                        _draw_avatar(v.user_scn, avatar, k, 0.012)
                v.sync()
                time.sleep(max(0.0, 1.0 / replay.fps - (time.perf_counter() - t0)))
