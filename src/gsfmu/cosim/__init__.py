"""The AUV co-simulation: the three FMUs wired for the master, the run, the artifacts it needs."""
