# genea2023.yaml with the choices of the PUBLIC CODE where it differs from the paper (docs/model.md):
# text + audio summed into CSMP (768-d input), CSMP windows with hop 500 (training and inference), and
# guidance by mixing a conditional model with a separately trained unconditional one: train this
# config, then a copy with `denoiser: {conditional: false}`, and pass the latter to
# `embody generate --unconditional-checkpoint`. Sources of the other values: see genea2023.yaml.
name: genea2023_public_code
motion_dim: 74            # the GENEA 2023 feature vector of the public CSMP code; the data's size wins at training
features:
  audio_model: facebook/data2vec-audio-base-960h
  text_model: facebook/data2vec-text-base
  dim: 768
  fps: 30.0
csmp:
  width: 768
  layers: 6
  heads: 8
  context: 500
  embed_dim: 512
  combine: sum            # public GestCLIP code (paper: concat)
  temperature_init: 0.07
  train_hop: 500          # public chunking code (paper: 250)
  infer_hop: 500          # public embed(): non-overlapping windows
  agents: [main, interlocutor]
  batch_size: 64
  lr: 5.0e-6
  weight_decay: 1.0e-6
  max_steps: 20000
  grad_clip: 1.0
denoiser:
  residual_channels: 256  # LDA
  embedding_dim: 512
  residual_blocks: 15     # paper
  tisa_layers_per_block: 3  # paper
  heads: 8
  ff_dim: 1024
  dropout: 0.1
  dilation_cycle: [0, 1, 2]
  norm: t5                # LDA
  pre_ln: false
  tisa_kernels: 21
  seq_len: 150
  min_fov: 5
diffusion:
  steps: 100              # LDA
  beta_start: 0.0074      # LDA
  beta_end: 0.78          # LDA
  guidance: separate      # public LDA code: separately trained models mixed at sampling
  p_uncond: 0.1           # unused by separate guidance (project default)
  guidance_scale: 1.0     # project: no published scale for GENEA; 0 = the conditional model
  sampler: ddpm
  ddim_steps: 20
  clip_x0: 0.0            # LDA: no clipping of the predicted clean motion
train:
  window: 150
  batch_size: 80
  lr: 6.0e-4
  warmup_steps: 3000
  decay_gamma: 0.99995
  decay_every: 10
  grad_clip: 25.0
  max_steps: 387400        # paper: 387.4k steps
  save_every: 2000
  log_every: 50
  seed: 553335
  time_stretch_p: 0.1     # LDA
  time_stretch_range: 0.1
generate:
  chunk_frames: 1800
  chunk_overlap: 150
