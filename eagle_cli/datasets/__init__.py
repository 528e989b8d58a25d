"""Datasets built from real imagery (the shipped DAVIS-2016 and VOT frames), in the Ego4D VQ2D layout.

May import: synth, data_schemas, config, utils, errors, geometry.
"""

from eagle_cli.datasets.real_splice import build_spliced_dataset

__all__ = ["build_spliced_dataset"]
