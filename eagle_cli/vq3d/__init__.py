"""VQ3D: lifting 2D response tracks to 3D with per-clip geometry (`eagle predict vq3d`, `eagle predict
all`, `eagle geometry ego4d`).

job.py           VQ3DJob (what one run reads and writes), input checks, schema validation, alignment
tasks.py         the query tasks: each VQ3D query set with its query frame and 2D response track
clip_geometry.py a clip's geometry from the job's provider, aligned to benchmark coordinates
geometry.py      ClipGeometry (pose, K, depth source per frame) and its Sim(3) alignment
given.py         `given` geometry: the <clip_uid>.npz sidecars (format, reading, writing)
colmap.py        `colmap` geometry: pycolmap SfM on a subset of the clip's frames
vggt.py          `vggt` geometry: the VGGT-1B network (optional package and weights)
frames.py        a clip's frames for colmap / vggt, from the frame cache or the video
aggregation.py   per-view lifting and the weighted aggregation of a query's views
results.py       per-query detail records, the official merged results and their files
resume.py        per-clip result files (parts), their keys and the VQ3D config hash
predict.py       `run_vq3d`: the whole run (resume, Ray, shards)
predict_all.py   `eagle predict all`: VQ2D then VQ3D as one job
ground_truth.py  gt_3d_vec_world / gt_3d_vec of the merged results
ego4d_poses.py   Ego4D's released camera poses -> given sidecars
visualize.py     per-clip .ply / .png plots
provenance.py    the "weights: ..." line of the geometry

May import: eagle_cli.vq2d and the layers below it (baselines, model, preprocess, eval, datasets, scale,
data_schemas, synth, config, utils, inputs, errors, geometry); never train, report or cli.
"""
