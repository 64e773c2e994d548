"""The paper's control law and its parts: regions, formation, collision avoidance, trap command,
stage control, task timelines, simple controllers. Imports no plant and no simulator: a
controller built here drives a simulated or a real rig through :mod:`microhands.interface`.
"""
