"""What people run: evolution, races, tournaments and the ``racearena`` command line."""
