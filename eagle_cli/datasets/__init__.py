"""Datasets built from real imagery in the Ego4D VQ2D layout: the spliced DAVIS-2016 / VOT set
(real_splice.py) and the tracking-sequence set (real_tracking.py: LTMU leave-and-return, OTB splices).

May import: synth, data_schemas, config, utils, errors, geometry.
"""

from eagle_cli.datasets.real_splice import build_spliced_dataset
from eagle_cli.datasets.real_tracking import build_tracking_dataset

__all__ = ["build_spliced_dataset", "build_tracking_dataset"]
