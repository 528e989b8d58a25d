"""EAGLE's two online-learned memories and what they share.

- `amm`: the appearance-aware meta-learning memory (AMM), the segmentation branch's target model sigma;
- `glm`: the geometry-aware localisation memory (GLM), the tracking branch's correlation filter c, its scale
  pyramid and response calibration;
- `bank`: the memory bank both keep their samples in (capacity, permanent query samples, FIFO), the
  admission rule and the sample crop;
- `label_encoder`: the AMM's P (pseudo labels) and W (re-weighting), weight-free and learned.

Both memories learn with `eagle_cli.model.learners` (the shared steepest-descent engine). May import
`eagle_cli.model.learners` and the layers below eagle_cli.model (eagle_cli.config, eagle_cli.utils,
eagle_cli.errors, eagle_cli.geometry, ...); nothing else of eagle_cli.model (the learned encoders are
passed in by the localizer).
"""
