# The GENEA 2023 configuration of Deichler, Mehta, Alexanderson & Beskow (team SG): CSMP-conditioned
# LDA with classifier-free guidance. Every value says where it comes from (docs/model.md, "Where each
# value comes from"):
#   paper     the GENEA 2023 paper states it
#   LDA       not in the paper; LDA's public gesture config (ListenDenoiseAction
#             hparams/diffusion_zeggs_LDA.yaml, seed from its train.py), the system the paper builds on
#   GestCLIP  not in the paper; the public CSMP code (shivammehta25/CLIP, branch GestCLIP)
#   project   in none of them: embody's own choice, with the reason
name: genea2023
motion_dim: 74            # GestCLIP (its motion_dim); replaced by the data's size at training
features:
  audio_model: facebook/data2vec-audio-base-960h  # project: paper says data2vec; the 768-d base model
  text_model: facebook/data2vec-text-base         # project: likewise (the exact ids are not published)
  dim: 768                # paper (data2vec base hidden size)
  fps: 30.0               # paper
csmp:
  width: 768              # GestCLIP
  layers: 6               # GestCLIP
  heads: 8                # GestCLIP
  context: 500            # GestCLIP (500 frames, 16.7 s)
  embed_dim: 512          # paper (2 x 512 = the 1024-d conditioning)
  combine: concat         # paper: concatenated text+audio; GestCLIP sums them ("sum")
  temperature_init: 0.07  # GestCLIP (CLIP's initial temperature)
  train_hop: 250          # paper; GestCLIP's chunking effectively used 500
  infer_hop: 250          # project: cross-faded overlapping windows (GestCLIP: 500, seams at edges)
  agents: [main, interlocutor]  # paper (and GestCLIP): CSMP trains on both agents
  batch_size: 64          # GestCLIP
  lr: 5.0e-6              # GestCLIP (its default; its train.py sweeps 1e-5 .. 1e-6)
  weight_decay: 1.0e-6    # GestCLIP
  max_steps: 20000        # project: GestCLIP stops early on val loss (its checkpoint: step 7656)
  grad_clip: 1.0          # project
denoiser:
  residual_channels: 256  # LDA
  embedding_dim: 512      # LDA
  residual_blocks: 15     # paper
  tisa_layers_per_block: 3  # paper
  heads: 8                # LDA
  ff_dim: 1024            # LDA
  dropout: 0.1            # LDA
  dilation_cycle: [0, 1, 2]  # LDA
  norm: t5                # LDA
  pre_ln: false           # LDA
  tisa_kernels: 21        # LDA (its TISA code)
  seq_len: 150            # LDA
  min_fov: 5              # LDA (its TISA code)
diffusion:
  steps: 100              # LDA
  beta_start: 0.0074      # LDA
  beta_end: 0.78          # LDA
  guidance: dropout       # paper: classifier-free guidance; "separate" = the public LDA code's form
  p_uncond: 0.1           # project: the paper gives no rate and LDA trains no dropout; 0.1 as in MDM
  guidance_scale: 1.0     # project: the paper gives no scale; pick it with `embody evaluate --guidance`
  sampler: ddpm           # LDA (ancestral DDPM over all steps)
  ddim_steps: 20          # project (the ddim option only)
  clip_x0: 0.0            # LDA: no clipping of the predicted clean motion
train:
  window: 150             # LDA
  batch_size: 80          # LDA
  lr: 6.0e-4              # LDA
  warmup_steps: 3000      # LDA
  decay_gamma: 0.99995    # LDA
  decay_every: 10         # LDA
  grad_clip: 25.0         # LDA
  max_steps: 387400       # paper: 387.4k steps (one RTX 3090)
  save_every: 2000        # project
  log_every: 50           # project
  seed: 553335            # LDA
  time_stretch_p: 0.1     # LDA
  time_stretch_range: 0.1  # LDA
generate:
  chunk_frames: 1800      # project: bounded memory for long inputs (LDA samples in one pass)
  chunk_overlap: 150      # project
