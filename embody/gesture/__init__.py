"""The gesture model (GENEA 2023, team SG): data2vec speech features -> CSMP -> LDA/TISA denoiser -> BVH.

Modules: ``features`` (audio/word timings -> 30 fps data2vec features), ``dataset`` (the training cache
``embody prepare`` writes), ``csmp`` (contrastive speech/motion encoders), ``tisa`` and ``denoiser``
(the LDA residual network), ``diffusion`` (DDPM/DDIM, classifier-free guidance), ``train``,
``generate`` (``GestureGenerator``), ``checkpoint``, ``config``; ``fgd`` (FGD feature extractor, for
evaluation). torch is imported only inside this package (and ``embody.serve``); see docs/model.md.
"""
