"""Ego4D VQ2D / VQ3D scoring, bit-identical to the official scorers (see docs/evaluation.md).

eval.vq2d.evaluate_vq2d(gt, pred, match=, allow_missing=, ties=) and eval.vq3d.evaluate_vq3d(results)
work on parsed JSON dicts; eval.run has the file-level entry points behind `eagle evaluate`, where
well-formed VQ2D files are decoded typed (eval.vq2d_decode) and scored without numpy (eval.vq2d_pure, the
metrics) or with it (eval.vq2d_fast, the whole report), bit for bit as the reference path. Modules stay
light at import (eval.vq2d_pure, eval.vq2d_decode, eval.introsort, eval.pairwise_sum and eval.constants
import no numpy) so the CLI starts fast.

May import: data_schemas, eagle_cli.errors, eagle_cli.utils; nothing of the model or the pipeline.
"""
