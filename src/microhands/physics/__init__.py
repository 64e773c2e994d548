"""The plant: physical parameters and laws, bodies, contact geometry, stage, actuators and the
contact and rigid-grasp plants. Imports nothing of control, vision, scenario or experiments.
"""
