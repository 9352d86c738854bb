"""The wire protocol between the robot firmware and the ground station.

``spec`` is the one definition of every message; the C header the firmware
compiles against is generated from it by ``codegen``.
"""
