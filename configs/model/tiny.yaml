# A tiny configuration for tests and CPU smoke runs: same structure as genea2023.yaml, minute sizes.
name: tiny
motion_dim: 12
features: {audio_model: facebook/data2vec-audio-base-960h, text_model: facebook/data2vec-text-base, dim: 32, fps: 30.0}
csmp: {width: 32, layers: 1, heads: 2, context: 60, embed_dim: 16, combine: concat, train_hop: 30, infer_hop: 30,
       batch_size: 8, lr: 1.0e-3, weight_decay: 1.0e-6, max_steps: 50, grad_clip: 1.0}
denoiser: {residual_channels: 32, embedding_dim: 32, residual_blocks: 3, tisa_layers_per_block: 1, heads: 2,
           ff_dim: 64, dropout: 0.0, dilation_cycle: [0, 1, 2], norm: t5, tisa_kernels: 5, seq_len: 40, min_fov: 5}
diffusion: {steps: 20, beta_start: 0.01, beta_end: 0.5, guidance: dropout, p_uncond: 0.2, guidance_scale: 1.0,
            sampler: ddpm, ddim_steps: 5, clip_x0: 5.0}
train: {window: 40, batch_size: 8, lr: 2.0e-3, warmup_steps: 10, decay_gamma: 0.999, decay_every: 1, grad_clip: 5.0,
        max_steps: 100, save_every: 50, log_every: 10, seed: 1}
generate: {chunk_frames: 120, chunk_overlap: 30}
