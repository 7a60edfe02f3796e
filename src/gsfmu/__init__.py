"""gsfmu: gain-scheduled trajectory-tracking control of an AUV as FMI 2.0 co-simulation FMUs.

Implements Silvestre, Pascoal & Kaminer, "On the design of gain-scheduled trajectory
tracking controllers" (2002).  Conventions: :mod:`gsfmu.conventions`.
"""
__version__ = "0.1.0"
