"""Gain design and filter preview for the paper's balancing robot.

``model`` holds the paper's plant (Table 1) and its linear models, ``lqr``
designs and validates gains with python-control, ``kalman_preview`` runs a
candidate Kalman tuning over recorded IMU data with filterpy, ``friction``
identifies the cart friction ``b`` from a recording, and ``report`` is the
``groundstation design`` command's output.
"""
