"""`eagle train`: learn EAGLE's P, W, GLM labels, regularisations, kappa and decoder on episodes.

- `data`: training sequences (synthetic, DAVIS, box-only) and the seeded episode sampler;
- `episode`: the differentiable forward pass of one episode, through the localizer's own per-frame
  `EagleLocalizer.step` (public methods of the localizer and its memories only);
- `losses`: the Lovasz hinge (L_seg) and DiMP's hinge loss (L_tck);
- `trainer`: the loop (AdamW, warm-up and decay), atomic checkpoints, bit-for-bit resume, the log.

May import eagle_cli.vq2d, eagle_cli.baselines, eagle_cli.model and the layers below them; never
eagle_cli.vq3d (same layer), report or cli.
"""
