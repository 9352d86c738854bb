"""The live web UI (viser): the only viser importer in the station."""
