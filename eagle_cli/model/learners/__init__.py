"""The one steepest-descent engine both memories learn with (DiMP / LWL style).

- `steepest_descent`: the engine (Gauss-Newton steepest descent with exact line search, optionally
  monotone; unrolled in the autograd graph for training), generic over residual modules;
- `residuals`: the residual modules it minimises, the AMM's (weighted least squares on P, W) and the
  GLM's (DiMP's hinge / mask residual);
- `filters`: the filter ops (features * filter, its transpose, padding and output-grid offsets).

May import only the layers below eagle_cli.model (eagle_cli.config, eagle_cli.utils, eagle_cli.errors,
eagle_cli.geometry, ...) and itself; nothing else of eagle_cli.model.
"""
