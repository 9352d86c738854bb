"""Bring-up: guided checks that find a robot's wiring and mounting mistakes before its first ARM.

Each step watches the robot's own telemetry while the user (or, in simulation,
the scenario socket's hand) does one thing to it, and ends in a verdict with
the fix: the IMU's mounting (``mounting``), the gyro's calibration, each
motor's polarity and each encoder's direction, the encoders' counts per
revolution, the loop's timing.
"""
