"""Offline dataset building, CQL training, and the critic that ranks candidates.

Layer 3: imports the ``encomp`` core and stages, never the pipeline.
"""
