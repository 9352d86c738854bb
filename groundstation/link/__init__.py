"""The serial link to the robot: the only pyserial importer."""
