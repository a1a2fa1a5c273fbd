"""The FGD feature extractor: a convolutional motion autoencoder trained on the training data.

GENEA 2023's numerical metric (its ``evaluation_metric/``, after Yoon et al. 2020) encodes 30-frame
windows (stride 15) of the 3D positions of 56 joints (168 values per frame), z-normalised with the
training set's per-dimension mean and standard deviation, into a 32-d latent, and reports the Fréchet
distance between the latents of generated and natural motion. The official checkpoint was trained on
positions from pymo, which doubles every TWH bone (it adds the position channels to the offsets), so
it does not fit correctly computed positions; embody therefore trains its own extractor on the
training data with the same architecture and recipe (Adam lr 5e-4, betas (0.5, 0.999), batch 64, L1
on poses plus L1 on their frame-to-frame differences, 50 epochs). This is our implementation of that
description, not a copy of the challenge code.

- ``train_fgd(config_path, data_dir, out_dir, max_steps=None) -> Path`` (``embody train fgd``);
- ``load_fgd(path) -> FGDEncoder`` with ``encode(windows)`` used by ``embody evaluate``;
- ``FGD_JOINTS`` and ``fgd_positions(motion)``: the 56 joints and their (T, 168) positions in metres.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from embody.gesture.errors import CheckpointError, ConfigError, GestureError

CHECKPOINT_FORMAT = "embody-fgd/1"

#: The 56 joints of the GENEA 2023 FGD: body_world, b_root, legs without feet, spine, arms with all
#: finger joints, neck and head (the challenge's ``extract_joint_positions.py`` selection).
FGD_JOINTS: tuple[str, ...] = (
    "body_world", "b_root", "b_l_upleg", "b_l_leg", "b_r_upleg", "b_r_leg",
    "b_spine0", "b_spine1", "b_spine2", "b_spine3",
    "b_l_shoulder", "b_l_arm", "b_l_arm_twist", "b_l_forearm", "b_l_wrist_twist", "b_l_wrist",
    "b_l_pinky1", "b_l_pinky2", "b_l_pinky3", "b_l_ring1", "b_l_ring2", "b_l_ring3",
    "b_l_middle1", "b_l_middle2", "b_l_middle3", "b_l_index1", "b_l_index2", "b_l_index3",
    "b_l_thumb0", "b_l_thumb1", "b_l_thumb2", "b_l_thumb3",
    "b_r_shoulder", "b_r_arm", "b_r_arm_twist", "b_r_forearm", "b_r_wrist_twist", "b_r_wrist",
    "b_r_thumb0", "b_r_thumb1", "b_r_thumb2", "b_r_thumb3",
    "b_r_pinky1", "b_r_pinky2", "b_r_pinky3", "b_r_middle1", "b_r_middle2", "b_r_middle3",
    "b_r_ring1", "b_r_ring2", "b_r_ring3", "b_r_index1", "b_r_index2", "b_r_index3",
    "b_neck0", "b_head",
)  # fmt: skip
assert len(FGD_JOINTS) == 56

STD_FLOOR = 1e-3  # metres: dimensions that never move (body_world) are not blown up by 1/std


class FGDError(GestureError):
    """FGD data or checkpoint problems (exit 2)."""


@dataclass
class FGDConfig:
    n_frames: int = 30
    stride: int = 15
    latent_dim: int = 32
    batch_size: int = 64
    lr: float = 5e-4
    betas: tuple[float, float] = (0.5, 0.999)
    epochs: int = 50
    max_steps: int | None = None
    seed: int = 0
    split: str = "trn"
    role: str = "main-agent"
    device: str = "auto"

    @classmethod
    def from_yaml(cls, path: str | Path) -> FGDConfig:
        """Read through the shared reader (embody.yamlconf): unknown keys and out-of-range values are
        refused with their key path; the settings may sit at the top level or under ``fgd:``."""
        from embody.yamlconf import Problems, Section, read_yaml_mapping

        path = Path(path)
        raw = read_yaml_mapping(path, ConfigError, "FGD config")
        problems = Problems(str(path), ConfigError)
        top = Section(problems, raw)
        sec = top.section("fgd") if "fgd" in raw else top
        if sec is not top:
            top.finish()
        sec.choice("model", ["fgd"], "fgd")
        d = cls()
        cfg = cls(
            n_frames=sec.integer("n_frames", d.n_frames, lo=8),
            stride=sec.integer("stride", d.stride, lo=1),
            latent_dim=sec.integer("latent_dim", d.latent_dim, lo=1),
            batch_size=sec.integer("batch_size", d.batch_size, lo=2),
            lr=sec.number("lr", d.lr, lo=0, lo_open=True),
            betas=tuple(sec.numbers("betas", list(d.betas), length=2, lo=0, hi=1)),  # type: ignore[arg-type]
            epochs=sec.integer("epochs", d.epochs, lo=1),
            max_steps=sec.integer("max_steps", d.max_steps, lo=1),
            seed=sec.integer("seed", d.seed),
            split=sec.choice("split", ["trn", "val", "tst"], d.split),
            role=sec.choice("role", ["main-agent", "interloctr"], d.role),
            device=sec.string("device", d.device),
        )
        sec.finish()
        problems.raise_if_any()
        return cfg


# ------------------------------------------------------------------------------------------ data
def fgd_positions(motion) -> np.ndarray:
    """(T, 168) positions in metres of the 56 FGD joints, resampled to 30 fps when needed."""
    from embody.motion import forward_kinematics

    if abs(motion.fps - 30.0) > 1e-6:
        motion = motion.resample(30.0)
    names = list(motion.skeleton.names)
    missing = [j for j in FGD_JOINTS if j not in names]
    if missing:
        raise FGDError(
            f"skeleton lacks {len(missing)} of the 56 FGD joints ({', '.join(missing[:5])}"
            f"{', ...' if len(missing) > 5 else ''}): FGD needs the GENEA 2023 / TWH skeleton"
        )
    pos, _ = forward_kinematics(motion)
    idx = [names.index(j) for j in FGD_JOINTS]
    return pos[:, idx].reshape(pos.shape[0], -1)


def bvh_positions(path: Path) -> np.ndarray:
    from embody.motion import read_bvh

    try:
        return fgd_positions(read_bvh(path))
    except FGDError as exc:
        raise FGDError(f"{path}: {exc}") from None


def training_bvhs(
    data_dir: str | Path, split: str = "trn", role: str = "main-agent", exclude: set[str] | None = None
) -> list[Path]:
    """BVHs to train on: ``DIR/<split>/<role>/bvh/*.bvh`` of a GENEA download, else every BVH under DIR,
    less the takes whose stem is in ``exclude`` (``embody prepare``'s exclude.txt: popping joints and
    other broken mocap would teach the feature extractor that they are normal motion)."""
    root = Path(data_dir)
    if not root.is_dir():
        raise FGDError(f"{root}: training data folder not found")
    genea = root / split / role / "bvh"
    files = sorted(genea.glob("*.bvh")) if genea.is_dir() else sorted(root.rglob("*.bvh"))
    if not files:
        raise FGDError(f"{root}: no BVH files (expected {split}/{role}/bvh/*.bvh or *.bvh)")
    kept = [f for f in files if f.stem not in (exclude or set())]
    if not kept:
        raise FGDError(f"{root}: all {len(files)} BVH file(s) are in the exclusion list")
    return kept


def read_exclusion_file(path: str | Path) -> set[str]:
    """Stems of an exclude.txt (``#`` comments, blank lines ignored); a missing file is an error here,
    since the user named it."""
    from embody.data.prepare import read_exclusions

    path = Path(path)
    if not path.is_file():
        raise FGDError(f"{path}: exclusion list not found")
    return read_exclusions(path)


def make_windows(seqs: list[np.ndarray], n_frames: int, stride: int) -> np.ndarray:
    out = [s[i : i + n_frames] for s in seqs for i in range(0, len(s) - n_frames + 1, stride)]
    if not out:
        return np.zeros((0, n_frames, seqs[0].shape[1] if seqs else 168), dtype=np.float32)
    return np.stack(out).astype(np.float32)


# ------------------------------------------------------------------------------------------ model
def _build(pose_dim: int, n_frames: int, latent_dim: int):
    import torch
    from torch import nn

    def block(cin: int, cout: int, k: int = 3, s: int = 1) -> nn.Sequential:
        return nn.Sequential(nn.Conv1d(cin, cout, k, stride=s), nn.BatchNorm1d(cout), nn.LeakyReLU(0.2, True))

    class FGDAutoencoder(nn.Module):
        """Conv encoder (D->128->64->64 stride 2->32) + MLP to the latent; MLP + transposed convs back."""

        def __init__(self) -> None:
            super().__init__()
            self.conv = nn.Sequential(
                block(pose_dim, 128), block(128, 64), block(64, 64, 4, 2), nn.Conv1d(64, 32, 3)
            )
            with torch.no_grad():
                flat = self.conv(torch.zeros(2, pose_dim, n_frames)).flatten(1).shape[1]
            self.enc_mlp = nn.Sequential(
                nn.Linear(flat, 256), nn.BatchNorm1d(256), nn.LeakyReLU(0.2, True),
                nn.Linear(256, 128), nn.BatchNorm1d(128), nn.LeakyReLU(0.2, True),
                nn.Linear(128, latent_dim),
            )  # fmt: skip
            self.dec_mlp = nn.Sequential(
                nn.Linear(latent_dim, 64),
                nn.BatchNorm1d(64),
                nn.LeakyReLU(0.2, True),
                nn.Linear(64, 4 * n_frames),
            )
            # lengths: T -> T+2 -> T+4 -> T+2 -> T
            self.deconv = nn.Sequential(
                nn.ConvTranspose1d(4, 32, 3), nn.BatchNorm1d(32), nn.LeakyReLU(0.2, True),
                nn.ConvTranspose1d(32, 32, 3), nn.BatchNorm1d(32), nn.LeakyReLU(0.2, True),
                nn.Conv1d(32, 32, 3), nn.Conv1d(32, pose_dim, 3),
            )  # fmt: skip
            self.n_frames = n_frames

        def encode(self, x):  # (B, T, D) -> (B, latent)
            return self.enc_mlp(self.conv(x.transpose(1, 2)).flatten(1))

        def decode(self, z):  # (B, latent) -> (B, T, D)
            h = self.dec_mlp(z).view(z.shape[0], 4, self.n_frames)
            return self.deconv(h).transpose(1, 2)

        def forward(self, x):
            z = self.encode(x)
            return z, self.decode(z)

    return FGDAutoencoder()


def reconstruction_loss(x, y):
    """L1 on poses plus L1 on frame-to-frame differences (the challenge recipe)."""
    import torch.nn.functional as F

    return F.l1_loss(y, x) + F.l1_loss(y[:, 1:] - y[:, :-1], x[:, 1:] - x[:, :-1])


def _device(name: str):
    import torch

    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


def train_fgd(
    config_path: str | Path,
    data_dir: str | Path,
    out_dir: str | Path,
    max_steps: int | None = None,
    exclude: str | Path | None = None,
) -> Path:
    """Train the FGD autoencoder on the BVHs of ``data_dir`` (less the takes listed in the ``exclude``
    file, e.g. ``embody prepare``'s exclude.txt); returns the checkpoint path (``fgd.pt``)."""
    import torch

    cfg = FGDConfig.from_yaml(config_path)
    if max_steps is not None:
        if max_steps < 1:
            raise ConfigError(f"--max-steps {max_steps}: expected at least 1")
        cfg.max_steps = max_steps
    excluded = read_exclusion_file(exclude) if exclude is not None else set()
    files = training_bvhs(data_dir, cfg.split, cfg.role, excluded)
    seqs = [bvh_positions(f) for f in files]
    windows = make_windows(seqs, cfg.n_frames, cfg.stride)
    if len(windows) < 2:
        raise FGDError(
            f"{data_dir}: {len(windows)} window(s) of {cfg.n_frames} frames in {len(files)} BVH file(s); "
            "training needs at least 2"
        )
    mean = windows.reshape(-1, windows.shape[2]).mean(0)
    std = np.maximum(windows.reshape(-1, windows.shape[2]).std(0), STD_FLOOR)
    data = torch.from_numpy((windows - mean) / std)
    torch.manual_seed(cfg.seed)
    dev = _device(cfg.device)
    net = _build(data.shape[2], cfg.n_frames, cfg.latent_dim).to(dev)
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr, betas=tuple(cfg.betas))
    batch = min(cfg.batch_size, len(data))
    steps_per_epoch = max(len(data) // batch, 1)
    total = cfg.max_steps if cfg.max_steps is not None else cfg.epochs * steps_per_epoch
    gen = torch.Generator().manual_seed(cfg.seed)
    step, losses, t0 = 0, [], time.monotonic()
    net.train()
    while step < total:
        perm = torch.randperm(len(data), generator=gen)
        for b in range(steps_per_epoch):
            x = data[perm[b * batch : (b + 1) * batch]].to(dev)
            _, y = net(x)
            loss = reconstruction_loss(x, y)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            losses.append(float(loss.detach()))
            step += 1
            if step >= total:
                break
    net.eval()
    with torch.no_grad():
        recon = []
        for b in range(0, len(data), 256):
            x = data[b : b + 256].to(dev)
            recon.append(float(reconstruction_loss(x, net(x)[1])) * len(x))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "fgd.pt"
    ckpt = {
        "format": CHECKPOINT_FORMAT,
        "state_dict": {k: v.detach().cpu() for k, v in net.state_dict().items()},
        "pose_dim": int(data.shape[2]),
        "n_frames": cfg.n_frames,
        "stride": cfg.stride,
        "latent_dim": cfg.latent_dim,
        "joints": list(FGD_JOINTS),
        "mean": torch.from_numpy(mean.astype(np.float64)),
        "std": torch.from_numpy(std.astype(np.float64)),
        "steps": step,
        "train_windows": len(data),
        "excluded": sorted(excluded),
        "train_files": len(files),
        "final_loss": sum(recon) / len(data),
        "first_loss": losses[0],
        "seconds": time.monotonic() - t0,
    }
    tmp = path.with_name(path.name + ".part")
    torch.save(ckpt, tmp)
    tmp.replace(path)
    return path


# ------------------------------------------------------------------------------------------ loading
class FGDEncoder:
    """A trained FGD autoencoder's encoder with its normalisation: raw position windows -> latents."""

    def __init__(self, ckpt: dict, path: Path, device: str = "cpu"):
        import torch

        self.path = path
        self.n_frames = int(ckpt["n_frames"])
        self.stride = int(ckpt.get("stride", self.n_frames // 2))
        self.pose_dim = int(ckpt["pose_dim"])
        self.mean = np.asarray(ckpt["mean"], dtype=np.float64)
        self.std = np.asarray(ckpt["std"], dtype=np.float64)
        self.net = _build(self.pose_dim, self.n_frames, int(ckpt["latent_dim"]))
        try:
            self.net.load_state_dict(ckpt["state_dict"])
        except RuntimeError as exc:
            raise CheckpointError(
                f"{path}: weights do not fit the FGD autoencoder: {str(exc)[:200]}"
            ) from None
        self.net.eval()
        self.device = torch.device(device)
        self.net.to(self.device)
        self.final_loss = float(ckpt.get("final_loss", math.nan))

    def normalise(self, windows: np.ndarray) -> np.ndarray:
        return (np.asarray(windows, dtype=np.float64) - self.mean) / self.std

    def encode(self, windows: np.ndarray, batch: int = 512) -> np.ndarray:
        """(N, n_frames, 168) raw positions (metres) -> (N, latent) float64."""
        import torch

        w = np.asarray(windows)
        if w.ndim != 3 or w.shape[1:] != (self.n_frames, self.pose_dim):
            raise FGDError(f"windows of shape {w.shape}: expected (N, {self.n_frames}, {self.pose_dim})")
        x = torch.from_numpy(self.normalise(w).astype(np.float32))
        out = []
        with torch.no_grad():
            for b in range(0, len(x), batch):
                out.append(self.net.encode(x[b : b + batch].to(self.device)).cpu().numpy())
        return np.concatenate(out, axis=0).astype(np.float64) if out else np.zeros((0, 0))


def load_fgd(path: str | Path, device: str = "cpu") -> FGDEncoder:
    """Load a checkpoint written by :func:`train_fgd`."""
    import pickle

    import torch

    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: FGD checkpoint not found (train one with `embody train fgd`)")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except (RuntimeError, pickle.UnpicklingError, EOFError, ValueError) as exc:
        raise CheckpointError(f"{path}: not a readable torch checkpoint ({str(exc)[:120]})") from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        fmt = ckpt.get("format") if isinstance(ckpt, dict) else type(ckpt).__name__
        raise CheckpointError(f"{path}: format {fmt!r}, expected an FGD checkpoint ({CHECKPOINT_FORMAT!r})")
    return FGDEncoder(ckpt, path, device)
