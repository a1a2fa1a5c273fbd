# The bundled demo model (embody/assets/demo_model/gesture.pt), rebuilt by scripts/train_demo_model.sh:
# the paper's structure (CSMP + TISA residual denoiser + DDPM with classifier-free guidance) at a size
# that trains in about 30 minutes on one core of a 2-core CPU and samples 11 s of speech in seconds. Its
# speech features come from random-initialised data2vec-shaped encoders (64-d, bundled next to the
# checkpoint; no pretrained weights), its data from the synthetic co-speech corpus: it shows the
# machinery, not human-likeness.
name: demo
motion_dim: 97  # replaced by the data's at training time
features: {audio_model: embody/assets/demo_model/audio_encoder, text_model: embody/assets/demo_model/text_encoder,
           dim: 64, fps: 30.0}
csmp: {width: 64, layers: 2, heads: 4, context: 150, embed_dim: 32, combine: concat, train_hop: 75, infer_hop: 75,
       batch_size: 16, lr: 1.0e-3, weight_decay: 1.0e-6, warmup_steps: 50, max_steps: 400, grad_clip: 1.0}
denoiser: {residual_channels: 128, embedding_dim: 64, residual_blocks: 3, tisa_layers_per_block: 1, heads: 4,
           ff_dim: 256, dropout: 0.0, dilation_cycle: [0, 1, 2], norm: t5, tisa_kernels: 9, seq_len: 120, min_fov: 5}
# betas 0.001 -> 0.2 (abar_N ~ 2e-5, pure noise at the last step) instead of LDA's 0.0074 -> 0.78: a model
# trained for minutes does not blow up under them; clip_x0 guards the rest
# prediction x0 (MDM's target) instead of the paper's eps: trained for minutes, the eps model's samples
# carried per-frame residual noise (4.5 kinematic beats/s against the corpus's 0.85) and its beat
# consistency sat at chance; the x0 model's follows the speech (docs/demo.md, measured)
diffusion: {steps: 100, beta_start: 0.001, beta_end: 0.2, guidance: dropout, p_uncond: 0.1, guidance_scale: 1.0,
            sampler: ddim, ddim_steps: 25, clip_x0: 4.0, prediction: x0}
train: {window: 120, batch_size: 16, lr: 1.0e-3, warmup_steps: 100, decay_gamma: 0.999, decay_every: 10,
        grad_clip: 5.0, max_steps: 4000, save_every: 500, log_every: 50, seed: 20231, time_stretch_p: 0.1,
        time_stretch_range: 0.1}
generate: {chunk_frames: 600, chunk_overlap: 60}
