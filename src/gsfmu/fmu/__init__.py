"""FMI 2.0 co-simulation adapters (pythonfmu) over the numerical core; built by ``gsfmu build``.

The only place in the package that imports pythonfmu.  Each FMU class is a thin adapter:
variables in, a call into the core, variables out.
"""
