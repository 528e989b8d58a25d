"""`eagle preprocess`: decode clips to the 5 fps timeline, score blur, store letterboxed frames and visual
crops in the frame cache (cache.py: ClipCache, the only way later stages read frames).

May import: scale, data_schemas, config, utils, inputs, errors, geometry; nothing of the model.
"""
