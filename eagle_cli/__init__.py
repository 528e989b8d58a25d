"""eagle-vq: EAGLE visual query localization and an Ego4D VQ batch toolkit."""

__version__ = "0.1.0"
