"""Plotting (top layer). The only place in encomp-nav that imports matplotlib.

Submodules draw one family of figures each; all use the Agg backend and write
files, never open windows.
"""
import matplotlib

matplotlib.use("Agg")
