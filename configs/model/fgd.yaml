# FGD feature extractor (embody train fgd --config configs/model/fgd.yaml --data GENEA_ROOT --out DIR).
# The GENEA 2023 recipe: 30-frame windows of the 56 FGD joints' positions (stride 15), a conv
# autoencoder with a 32-d latent, Adam lr 5e-4 betas (0.5, 0.999), batch 64, L1 + L1 on velocities,
# 50 epochs over trn/main-agent/bvh. `--max-steps N` (or max_steps here) caps the run instead.
model: fgd
n_frames: 30
stride: 15
latent_dim: 32
batch_size: 64
lr: 5.0e-4
betas: [0.5, 0.999]
epochs: 50
max_steps: null
seed: 0
split: trn
role: main-agent
device: auto   # cuda when available, else cpu
