"""The camera side: synthetic camera, detection, tracking, TIFF stacks, the camera measurement
loop and the measurement models.
"""
