"""Plots and animations from result files. Imports no plant and no controller."""
