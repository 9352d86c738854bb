"""Ground station for a two-wheeled LQG balancing robot.

Data flows one way: ``link`` (serial port, frames) -> ``session`` (state hub)
-> ``ui`` (viser dashboard) and ``record`` (MCAP). ``design`` computes gains,
``sim`` starts the simulated robot, ``cli`` is the ``groundstation`` command.
"""

__version__ = "0.1.0"
