"""Synthetic egocentric VQ2D/VQ3D benchmark (`eagle synth`): scenes, camera walks, z-buffer rendering,
camera effects, official-format annotations, H.264 clips and geometry sidecars.

Entry point: `eagle_cli.synth.generate.generate_dataset(out_dir, options=None, **overrides)`.

May import: config, utils, errors, geometry.
"""
