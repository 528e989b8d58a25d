"""EAGLE, the method only: `localizer.EagleLocalizer` and the parts it is made of.

- `interfaces`: QueryInput, LocalizationResult and the Backbone / Localizer protocols;
- `backbones/` (frozen dense feature extractors) and `features` (per-clip feature reuse);
- `initial_mask`: the query mask (SAM or GrabCut);
- `memories/`: the AMM and the GLM, their memory bank and the AMM's label / weight encoders;
- `learners/`: the one steepest-descent engine both memories learn with, its residuals and filter ops;
- `fusion` (both branches -> p, mask, box, s_conf) and `verify` (the check against the query crop);
- `query_match`: the visual crop's features matched over whole frames (cosine, multi-scale): the
  feature-template baseline's core and EAGLE's presence curve (`fusion.presence=query_match`);
- `learned` (the torch modules `eagle train` learns) and `checkpoint` (their file: format, read, write);
- `localizer`: EagleLocalizer (`initialize`, the per-frame `step`, `track`, `update_memory`, `localize`).

May import the layers below it only (docs/layout.md): eagle_cli.preprocess, eval, eagle_cli.datasets,
eagle_cli.scale, data_schemas, eagle_cli.synth, eagle_cli.config, eagle_cli.utils, eagle_cli.inputs,
eagle_cli.errors, eagle_cli.geometry; never eagle_cli.baselines, vq2d, train, vq3d, report or cli. Inside
it, `learners/` imports nothing else of eagle_cli.model and `memories/` only `learners/`.
"""
