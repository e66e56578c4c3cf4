"""Candidate-path generation (OMPL), grid-optimal reference and baseline planners.

Layer 3: imports the ``encomp`` core and stages, never the pipeline.
"""
