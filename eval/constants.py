"""Constants of the official VQ2D scorer, in a module without imports (the numpy-free scorer,
eval.vq2d_pure, and the CLI's start-up path read them without loading numpy)."""

from __future__ import annotations

CHALLENGE = "ego4d_vq2d_challenge"  # the `challenge` header of a VQ2D prediction file
AP_THRESHOLDS = (0.25, 0.5, 0.75, 0.95)  # tAP / stAP average over these IoU thresholds
SUCCESS_THRESHOLD = 0.05  # only the 0.05 success threshold is reported
RECOVERY_THRESHOLD = 0.5  # only the 0.5 recovery threshold is reported
AREA_RANGE_ALL = (0.0, 1e10)  # stratum "all": lo <= area < hi for visual crop and response track
METRIC_KEYS = ("tAP", "tAP_25", "stAP", "stAP_25", "recovery", "success", "num_queries")
