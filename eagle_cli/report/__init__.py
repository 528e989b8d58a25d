"""`eagle report`: a static HTML page (index.html + PNGs, opened from disk) of one VQ2D prediction run.

categories.py names each query's failure; figures.py draws the pictures (reusing eagle_cli.vq2d.plots
for score curves and frame strips); render.py renders the page; build.py scores the run and puts it together.

May import: vq3d, train, vq2d and every layer below; only the CLI imports it.
"""
