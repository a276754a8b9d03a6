"""The configuration layer: what a run is set up with (the scenario and its settings), checked
before anything runs; nothing here needs an optional dependency."""
