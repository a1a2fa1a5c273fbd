# A small configuration that trains and samples on a CPU (benchmarks, smoke runs, the demo's fallback):
# the paper's structure (TISA residual blocks, CSMP, DDPM + guidance) at a fraction of its width.
name: cpu_small
motion_dim: 97
csmp: {width: 128, layers: 2, heads: 4, context: 500, embed_dim: 64, combine: concat, batch_size: 16,
       lr: 1.0e-4, max_steps: 2000}
denoiser: {residual_channels: 64, embedding_dim: 128, residual_blocks: 6, tisa_layers_per_block: 2, heads: 4,
           ff_dim: 256, dropout: 0.1, dilation_cycle: [0, 1, 2], norm: t5, seq_len: 150}
diffusion: {steps: 100, beta_start: 0.0074, beta_end: 0.78, guidance: dropout, p_uncond: 0.1, guidance_scale: 1.0,
            sampler: ddpm, ddim_steps: 20, clip_x0: 5.0}
train: {window: 150, batch_size: 16, lr: 6.0e-4, warmup_steps: 500, max_steps: 20000, save_every: 1000,
        log_every: 50}
