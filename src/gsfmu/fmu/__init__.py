"""FMI 2.0 co-simulation adapters (pythonfmu) over the numerical core; built by ``gsfmu build``.

The only place in the package that imports pythonfmu (but for :mod:`gsfmu.fmu.interface`,
the FMUs' variables, which does not).  Each FMU class is a thin adapter: variables in, a
call into the core, variables out.
"""
