"""Geometry maths with no domain knowledge: pinhole cameras and poses (camera.py), similarity transforms
Sim(3) and their robust fits (sim3.py), the letterbox transform of frames, points and boxes
(letterbox.py).

The bottom layer: imports nothing of eagle_cli (numpy, OpenCV and, lazily, pycolmap only).
"""
