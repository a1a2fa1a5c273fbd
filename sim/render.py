"""Render a validation replay: offscreen h264 mp4 (speech muxed in), a still frame, or MuJoCo's viewer.

Offscreen rendering works on a machine without display or GPU: ``MUJOCO_GL=egl`` (Mesa llvmpipe) is
defaulted by ``embody``; set ``MUJOCO_GL=osmesa`` where EGL is missing. Shadows and reflections are off.
The robot is drawn with its real look where its MJCF names a visual source (``<custom><text
name="embody_visual" data="menagerie:..."/>``) that is installed: that model's visual meshes are
attached to the bodies of the same names, for the eye only (kinematics and contacts stay the robot's
own MJCF); otherwise the collision primitives are drawn. The optional avatar is the source human
motion (BVH or motion npz), drawn as capsules at the robot's height beside it (or over it). A strip
under the scene shows the speech waveform with a playhead, the current word and a caption
(``sim.overlay``).
"""

from __future__ import annotations

import contextlib
import copy
import os
import tempfile
import threading
import weakref
import zipfile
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


def _place_avatar(avatar: Avatar, model: mujoco.MjModel, data: mujoco.MjData, replay: Replay,
                  overlay: bool = False) -> Avatar:
    """Scale the avatar to the robot's height and stand it beside the robot (to its right), or on it."""
    robot_top = _extent(model, data)[0]
    robot_y = data.xpos[1:, 1]
    pts = np.concatenate([avatar.starts[0], avatar.ends[0]])
    human_h = float(pts[:, 2].max() - pts[:, 2].min()) or 1.0
    floor = 0.0 if replay.sim.floating else float(data.xpos[1:, 2].min())
    scale = max(robot_top - floor, 0.1) / human_h
    ground = pts[:, 2].min()
    root_xy = pts[:, :2].mean(axis=0)
    gap = (robot_y.max() - robot_y.min()) * 0.5 + 0.25 * (robot_top - floor)
    offset = np.array([0.0, -(robot_y.max() - robot_y.min()) / 2 - gap, floor])
    if overlay:
        offset = np.array([float(data.xpos[1:, 0].mean()), float(robot_y.mean()), floor])

    def tf(p: np.ndarray) -> np.ndarray:
        q = p.copy()
        q[..., :2] -= root_xy
        q[..., 2] -= ground
        return q * scale + offset

    return Avatar(starts=tf(avatar.starts), ends=tf(avatar.ends))


def _camera(replay: Replay, data: mujoco.MjData, avatar: Avatar | None, aspect: float,
            fovy: float) -> mujoco.MjvCamera:
    """A free camera in front of the robot framing it whole, from the floor to above raised hands, and
    the avatar beside it when drawn (the distance fits whichever of height and width needs more)."""
    cfg = replay.sim.spec.validation.camera
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    top, bottom, centre = _extent(replay.sim.model, data)
    floor = 0.0 if replay.sim.floating else bottom
    height = max(top - floor, 0.1)
    lookat = np.array([centre[0], centre[1], floor + 0.55 * height])
    half_h = 0.66 * height  # the figure, raised arms and a little floor
    half_w = 0.0
    if avatar is not None:
        ys = np.concatenate([avatar.starts[:, :, 1].ravel(), avatar.ends[:, :, 1].ravel()])
        lo = min(float(np.percentile(ys, 1)), float(data.xpos[1:, 1].min()))
        hi = max(float(np.percentile(ys, 99)), float(data.xpos[1:, 1].max()))
        lookat[1] = (lo + hi) / 2
        half_w = (hi - lo) / 2 + 0.12 * height
    tan = np.tan(np.radians(fovy) / 2)
    cam.lookat[:] = lookat
    cam.distance = cfg.distance_scale * max(half_h / tan, half_w / (tan * aspect))
    cam.azimuth = cfg.azimuth  # default 180: looking along -x, at the front of an x-forward robot
    cam.elevation = cfg.elevation
    return cam


def _extent(model: mujoco.MjModel, data: mujoco.MjData) -> tuple[float, float, np.ndarray]:
    """Top and bottom (z) of the robot's drawn geoms (their bounding boxes turned into the world), and
    the centre of its bodies."""
    robot = [g for g in range(model.ngeom)
             if model.geom_bodyid[g] != 0 and int(model.geom_type[g]) != int(mujoco.mjtGeom.mjGEOM_PLANE)]
    if not robot:
        xyz = data.xpos[1:]
        return float(xyz[:, 2].max()), float(xyz[:, 2].min()), xyz.mean(axis=0)
    rot = data.geom_xmat[robot].reshape(-1, 3, 3)
    centre = data.geom_xpos[robot] + np.einsum("gij,gj->gi", rot, model.geom_aabb[robot, :3])
    reach = np.einsum("gj,gj->g", np.abs(rot[:, 2, :]), model.geom_aabb[robot, 3:])
    z = centre[:, 2]
    return float((z + reach).max()), float((z - reach).min()), data.xpos[1:].mean(axis=0)


def _draw_avatar(scene: mujoco.MjvScene, avatar: Avatar, frame: int, radius: float,
                 rgba: np.ndarray = AVATAR_RGBA) -> None:
    for a, b in zip(avatar.starts[frame], avatar.ends[frame], strict=True):
        if scene.ngeom >= scene.maxgeom:
            return
        if np.linalg.norm(b - a) < 1e-6:
            continue
        g = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), np.eye(3).ravel(),
                            rgba)
        mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_CAPSULE, radius, a, b)
        scene.ngeom += 1


def _scene_option(meshes: bool) -> mujoco.MjvOption:
    """Groups 0-3 (the primitives are the MJCF's group 3); with meshes attached (group 2) 3 is hidden."""
    opt = mujoco.MjvOption()
    for group in range(6):
        opt.geomgroup[group] = 1 if group in ((0, 1, 2) if meshes else (0, 1, 2, 3)) else 0
    return opt


VISUAL_TEXT = "embody_visual"
VISUAL_PREFIX = "embody_visual_"
LOOKS = ("auto", "meshes", "primitives")


def visual_source(replay: Replay) -> Path | None:
    """The installed model whose meshes give this robot its real look, or None (not named, or absent)."""
    from embody.robot import resolve_mjcf

    m = replay.sim.model
    i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TEXT, VISUAL_TEXT)
    if i < 0:
        return None
    a = int(m.text_adr[i])
    value = bytes(m.text_data[a : a + int(m.text_size[i])]).split(b"\0", 1)[0].decode()
    try:
        path = resolve_mjcf(value, Path(replay.sim.spec.mjcf).parent)
    except FileNotFoundError:
        return None
    return path if path.is_file() else None


#: Share of each visual mesh's triangles kept (CAD meshes carry ~1M triangles for the OP3, which a CPU
#: rasteriser draws at a frame every few seconds; a twelfth is indistinguishable at 720p).
MESH_KEEP = 1.0 / 12.0


@dataclass
class VisualMesh:
    body: str
    vert: np.ndarray  # (V, 3) float32, the mesh's own frame
    face: np.ndarray  # (T, 3) int32
    pos: np.ndarray  # geom position in the body
    quat: np.ndarray  # geom orientation in the body
    rgba: np.ndarray


def visual_meshes(source: Path) -> list[VisualMesh]:
    """The visual meshes (mesh geoms without contacts) of the model ``source``, decimated to ``MESH_KEEP``
    of their triangles with fast-simplification when installed; cached on disk (compiling the CAD meshes
    takes seconds) under ``$XDG_CACHE_HOME/embody/visual`` (default ``~/.cache``)."""
    import hashlib

    try:
        import fast_simplification
    except ImportError:  # the meshes as they are: correct, only slower to draw
        fast_simplification = None
    st = source.stat()
    key = hashlib.sha256(f"{source.resolve()}|{st.st_mtime_ns}|{st.st_size}|{MESH_KEEP}|"
                         f"{fast_simplification is not None}|{mujoco.__version__}".encode()).hexdigest()[:16]
    cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "embody" / "visual"
    path = cache / f"{source.parent.name}-{key}.npz"
    try:
        with np.load(path, allow_pickle=False) as z:
            return [VisualMesh(str(z[f"body{i}"]), z[f"vert{i}"], z[f"face{i}"], z[f"pos{i}"], z[f"quat{i}"],
                               z[f"rgba{i}"]) for i in range(int(z["n"]))]
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):  # none yet, or unreadable: rebuild
        pass
    m = mujoco.MjModel.from_xml_path(str(source))
    out = []
    for g in range(m.ngeom):
        is_mesh = int(m.geom_type[g]) == int(mujoco.mjtGeom.mjGEOM_MESH)
        if not is_mesh or m.geom_contype[g] or m.geom_conaffinity[g]:
            continue
        k = int(m.geom_dataid[g])
        va, vn = int(m.mesh_vertadr[k]), int(m.mesh_vertnum[k])
        fa, fn = int(m.mesh_faceadr[k]), int(m.mesh_facenum[k])
        vert, face = m.mesh_vert[va : va + vn].astype(np.float64), m.mesh_face[fa : fa + fn].astype(np.int64)
        if fast_simplification is not None and fn > 2000:
            vert, face = fast_simplification.simplify(vert, face, target_reduction=1.0 - MESH_KEEP)
        mat = int(m.geom_matid[g])
        rgba = m.mat_rgba[mat] if mat >= 0 else m.geom_rgba[g]
        out.append(VisualMesh(m.body(int(m.geom_bodyid[g])).name, vert.astype(np.float32),
                              face.astype(np.int32), m.geom_pos[g].copy(), m.geom_quat[g].copy(),
                              np.asarray(rgba, dtype=np.float64).copy()))
    try:
        cache.mkdir(parents=True, exist_ok=True)
        arrays = {"n": np.array(len(out))}
        for i, v in enumerate(out):
            arrays.update({f"body{i}": np.array(v.body), f"vert{i}": v.vert, f"face{i}": v.face,
                           f"pos{i}": v.pos, f"quat{i}": v.quat, f"rgba{i}": v.rgba})
        # a temporary file of this writer's own, then an atomic rename: two processes filling the cache
        # at once (parallel tests) never write into one file, and a reader sees a whole file or none
        fd, tmp = tempfile.mkstemp(dir=cache, prefix=f".{path.stem}.", suffix=".npz")
        try:
            os.close(fd)
            np.savez_compressed(tmp, **arrays)  # ends in .npz: numpy writes that very file
            os.replace(tmp, path)
        finally:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
    except OSError:  # a read-only home: render without the cache
        pass
    return out


def _attach_meshes(source: Path):
    """An ``MjSpec`` decorator adding ``source``'s visual meshes (no contacts, no mass) to the bodies of
    the same names."""
    meshes = visual_meshes(source)

    def decorate(mspec: mujoco.MjSpec) -> None:
        ours = {b.name for b in mspec.bodies}
        n = 0
        for i, v in enumerate(meshes):
            if v.body not in ours:
                continue
            mesh = mspec.add_mesh()
            mesh.name = f"{VISUAL_PREFIX}{i}"
            mesh.uservert = v.vert.ravel().tolist()
            mesh.userface = v.face.ravel().tolist()
            geom = mspec.body(v.body).add_geom()
            geom.type = mujoco.mjtGeom.mjGEOM_MESH
            geom.meshname = mesh.name
            geom.pos, geom.quat = v.pos, v.quat
            geom.contype = geom.conaffinity = 0
            geom.group = 2
            geom.mass = 0.0
            geom.rgba = v.rgba
            n += 1
        if not n:
            raise RenderError(f"{source}: no visual meshes on bodies of this robot's MJCF")

    return decorate


def look_used(replay: Replay, look: str = "auto") -> str:
    """What ``look`` draws for this robot here: ``meshes`` or ``primitives``."""
    return "meshes" if look != "primitives" and visual_source(replay) is not None else "primitives"


#: Compiled visual models per simulated model: (id of the ``SimModel``, mesh source and its file's state)
#: -> (weak reference to that ``SimModel``, visual model, meshes attached). Compiling the meshes' model
#: costs ~0.6 s (the OP3's 288k faces), paid once per replay instead of once per ``frames``/``still``
#: call (a report page's still and the video of the same replay, every frame request of a test). An
#: entry goes when its ``SimModel`` does; the weak reference also tells a reused ``id`` from its owner.
_VISUAL_MODELS: dict[tuple, tuple[weakref.ref, mujoco.MjModel, bool]] = {}
#: Re-entrant: the weak reference's callback (``_forget_visual_model``) runs wherever the garbage
#: collector does, which can be inside this module's own ``with _VISUAL_LOCK`` on the same thread.
_VISUAL_LOCK = threading.RLock()


def _visual_model(replay: Replay, look: str = "auto") -> tuple[mujoco.MjModel, bool]:
    """The replay's model with lights and sky (same qpos layout, so the replay's states apply), with the
    robot's meshes attached when ``look`` allows and they are installed; (model, meshes attached). The
    model is the caller's own copy (``frames`` sets its offscreen size and quality) of one compiled per
    replay, look and mesh file (``_VISUAL_MODELS``)."""
    if look not in LOOKS:
        raise UsageError(f"look {look!r}: expected one of {', '.join(LOOKS)}")
    source = visual_source(replay) if look != "primitives" else None
    if look == "meshes" and source is None:
        raise RenderError(f"{replay.sim.spec.name}: no visual meshes installed for this robot (its MJCF "
                          "names none, or Menagerie is missing: pip install 'embody[menagerie]' or set "
                          "MENAGERIE_ROOT)")
    sim = replay.sim
    state = None
    if source is not None:
        st = source.stat()
        state = (str(source.resolve()), st.st_mtime_ns, st.st_size, MESH_KEEP)
    key = (id(sim), state)
    with _VISUAL_LOCK:
        hit = _VISUAL_MODELS.get(key)
    if hit is None or hit[0]() is not sim:
        hit = (weakref.ref(sim, lambda _ref, key=key: _forget_visual_model(key, _ref)),
               *_compile_visual_model(replay, source))
        with _VISUAL_LOCK:
            _VISUAL_MODELS[key] = hit
    return copy.copy(hit[1]), hit[2]


def _forget_visual_model(key: tuple, ref: weakref.ref) -> None:
    with _VISUAL_LOCK:
        if key in _VISUAL_MODELS and _VISUAL_MODELS[key][0] is ref:
            del _VISUAL_MODELS[key]


def _compile_visual_model(replay: Replay, source: Path | None) -> tuple[mujoco.MjModel, bool]:
    from sim.model import build

    decorate = _attach_meshes(source) if source is not None else None
    model = build(replay.sim.spec, visual=True, decorate=decorate).model
    if model.nq != replay.sim.model.nq:  # pragma: no cover  (only if the MJCF changed underneath)
        return replay.sim.model, False
    return model, decorate is not None


def still(replay: Replay, frame: int, width: int = 640, height: int = 360,
          avatar: Avatar | None = None, look: str = "auto") -> np.ndarray:
    """One RGB image (H, W, 3) of the replay at ``frame``, framed as the video frames it."""
    return next(frames(replay, width, height, avatar, only=[frame], look=look, samples=4))


#: Multisampling for video frames: off. On a CPU rasteriser 4x MSAA made a 1280x576 frame cost 3.3x the
#: CPU (153 against 46 ms, measured with the robot and the skeleton drawn); at 720p the edges stay
#: acceptable. A single still (the report page) keeps 4x.
VIDEO_SAMPLES = 0


def frames(replay: Replay, width: int = 640, height: int = 360, avatar: Avatar | None = None,
           only: list[int] | None = None, look: str = "auto", overlay: bool = False,
           samples: int = VIDEO_SAMPLES):
    """Yield one RGB frame (H, W, 3) uint8 per trajectory frame (or per frame index in ``only``);
    ``samples``: multisampling (antialiasing) per pixel."""
    model, meshes = _visual_model(replay, look)
    model.vis.quality.offsamples = int(samples)
    model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), width)
    model.vis.global_.offheight = max(int(model.vis.global_.offheight), height)
    model.vis.quality.shadowsize = 0
    model.vis.quality.numslices = 16  # capsule tessellation: smooth at 720p, half the default triangles
    model.vis.quality.numstacks = 8
    data = mujoco.MjData(model)
    data.qpos[:] = replay.qpos[0]
    mujoco.mj_forward(model, data)
    if avatar is not None:
        avatar = _place_avatar(avatar, model, data, replay, overlay)
    cam = _camera(replay, data, avatar, width / height, float(model.vis.global_.fovy))
    opt = _scene_option(meshes)
    radius = 0.012 * max(float(data.xpos[1:, 2].max()) - (0.0 if replay.sim.floating else
                                                          float(data.xpos[1:, 2].min())), 0.1) / 0.5
    rgba = AVATAR_RGBA.copy()
    if overlay:
        rgba[3] = 0.55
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
        for k in range(replay.n_frames) if only is None else only:
            data.qpos[:] = replay.qpos[k]
            mujoco.mj_kinematics(model, data)
            renderer.update_scene(data, camera=cam, scene_option=opt)
            if avatar is not None:
                _draw_avatar(renderer.scene, avatar, k, radius, rgba)
            yield renderer.render()
    finally:
        renderer.close()


def check_audio(path: str | Path) -> float:
    """Seconds of speech in ``path``, or ``RenderError`` naming the file: missing, not audio (a BVH, say),
    no samples, or truncated (libsndfile finds fewer bytes than the WAV header declares). Called before
    any rendering, so ffmpeg never meets a file it would choke on half-way through an mp4."""
    import soundfile as sf

    path = Path(path)
    if not path.is_file():
        raise RenderError(f"{path}: no such audio file")
    try:
        info = sf.info(str(path))
    except (sf.LibsndfileError, RuntimeError) as exc:
        raise RenderError(f"{path}: not a readable audio file ({_sf_reason(exc)})") from None
    if info.frames <= 0 or info.samplerate <= 0:
        raise RenderError(f"{path}: the audio file holds no samples")
    truncated = [ln.strip() for ln in (info.extra_info or "").splitlines()
                 if ln.strip().startswith("data") and "should be" in ln]
    if truncated:
        raise RenderError(f"{path}: truncated audio file (libsndfile: {truncated[0]})")
    return info.frames / info.samplerate


def _sf_reason(exc: Exception) -> str:
    text = str(exc)
    return text.split(": ", 1)[-1] if text.startswith("Error opening") else text


STRIP_SHARE = 0.2  # of the video's height, for waveform, word and caption


def render_video(
    replay: Replay, out: str | Path, *, width: int = 1280, height: int = 720, audio: str | Path | None = None,
    avatar: Avatar | None = None, words: list[tuple[float, float, str]] | None = None,
    caption: list[str] | None = None, look: str = "auto", overlay: bool = False,
) -> Path:
    """Write the replay as an h264 mp4 at the trajectory's fps, muxing ``audio`` (AAC) when given: the
    scene on top, and, when there is speech or a caption, a strip under it (waveform, playhead, the
    word of ``words`` being spoken, up to two caption lines).

    The audio is checked first (``check_audio``); a failure half-way leaves no partial mp4 behind."""
    import imageio_ffmpeg

    from sim.overlay import Strip, load_speech

    out = Path(out)
    speech = None
    if audio is not None:
        check_audio(audio)
        speech = load_speech(audio, words)
    strip = None
    scene_h = height
    if speech is not None or caption:
        strip_h = max(int(round(height * STRIP_SHARE / 2)) * 2, 16)
        scene_h = height - strip_h
        strip = Strip(width, strip_h, replay.n_frames / replay.fps, speech, caption)
    out.parent.mkdir(parents=True, exist_ok=True)
    writer = imageio_ffmpeg.write_frames(
        str(out), (width, height), fps=replay.fps, codec="libx264", pix_fmt_out="yuv420p", quality=None,
        bitrate=None, macro_block_size=2, ffmpeg_log_level="error",
        output_params=["-crf", "23", "-preset", "veryfast"] + (["-shortest"] if audio else []),
        audio_path=str(audio) if audio else None, audio_codec="aac" if audio else None,
    )
    try:
        writer.send(None)
        for k, rgb in enumerate(frames(replay, width, scene_h, avatar, look=look, overlay=overlay)):
            if strip is not None:
                rgb = np.vstack([rgb, strip.frame(k / replay.fps)])
            writer.send(np.ascontiguousarray(rgb))
        writer.close()
    except BaseException:
        try:
            writer.close()
        except OSError:  # ffmpeg already gone (broken pipe): the original error says why
            pass
        out.unlink(missing_ok=True)
        raise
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
