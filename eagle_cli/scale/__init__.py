"""Scale-out: where work runs (executor.py: local processes or a Ray cluster) and which part of a file
one machine takes (shard.py: `--shard I/N`, clips split by weight).

May import: data_schemas, config, utils, inputs, errors; nothing of preprocess, the model or vq2d.
"""
