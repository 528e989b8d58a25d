"""The baselines EAGLE is measured against, behind the same `model.interfaces.Localizer`.

- `template`: `--method template`, multi-scale normalised cross-correlation of the visual crop on the
  frames' pixels (the floor EAGLE must beat);
- `feature_template`: `--method template --backbone NAME`, the same matching on a backbone's features.

May import eagle_cli.model and the layers below it (eagle_cli.preprocess, eval, eagle_cli.datasets,
eagle_cli.scale, data_schemas, eagle_cli.synth, eagle_cli.config, eagle_cli.utils, eagle_cli.inputs,
eagle_cli.errors, eagle_cli.geometry); never eagle_cli.vq2d, train, vq3d, report or cli.
"""
