"""Evolution: NSGA-II (Deb 2002) in islands, recipes, and runs with checkpoints.

``nsga2`` holds the pure selection operators, ``engine`` the island state and its
steps, ``recipe`` the TOML experiment recipes, ``run`` the loop that drives the
evaluations and writes the run directory.
"""
