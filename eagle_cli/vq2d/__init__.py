"""Running a 2D localizer over a VQ2D annotation file (`eagle predict vq2d`, `eagle plot`, `eagle merge`).

queries.py     the valid query sets of a file, in the official scorer's order, and the model input of one
checks.py      the input-checking pass before any query runs (caches, crops, weight files)
workers.py     query workers: build the localizer (EAGLE or a baseline), localize, write the record
records.py     per-query records: their path, resume keys, config hash and contents
postprocess.py per-frame scores -> the response window and its track
challenge.py   the challenge prediction file (the one builder of its layout)
run.py         `predict_vq2d`: the whole run (resume, worker pools, Ray, shards)
merge.py       `eagle merge`: shard part files -> one prediction file
plots.py       score curves and track overlays (`eagle plot vq2d`, and the report's pictures)
diagnose.py    records + GT tracks + frame truth -> eval.diagnostics (bench rows, `eagle report`)
provenance.py  the "weights: ..." line of a run

May import: eagle_cli.model, eagle_cli.baselines, and the layers below them (preprocess, eval,
scale, data_schemas, config, utils, errors, geometry); never vq3d, train, report or cli.
"""
