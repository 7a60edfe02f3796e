"""Building the FMUs: the archive, the bundled runtime, the frozen code, the host-load shim."""
