"""A small FMI 2.0 co-simulation master over fmpy: knows FMI and connection graphs, not AUVs.

Shaped after libcosim's nouns, one module each:

- :mod:`~gsfmu.master.slave`: the slave interface, :class:`Slave` (an FMU through fmpy),
  :class:`FakeSlave` (Python, for tests without FMUs) and :class:`CosimError` (a failed
  FMI call, naming time, slave, function and status);
- :mod:`~gsfmu.master.execution`: :class:`Execution` (slaves, :class:`Connection` s, the
  coupling scheme, time, statistics, observers);
- :mod:`~gsfmu.master.algorithms`: :class:`FixedStep`, :class:`Replay`, :class:`AtStepLimit`, the variable
  steps :class:`InputExtrapolationControlled` and :class:`ErrorControlled`, which report
  each step they take, reject or take back;
- :mod:`~gsfmu.master.observers`: :class:`Recorder`, :class:`Progress`.
"""
from gsfmu.master.algorithms import AtStepLimit, ErrorControlled, FixedStep, InputExtrapolationControlled, Replay
from gsfmu.master.execution import SCHEMES, Connection, Execution, Statistics, Step
from gsfmu.master.observers import Progress, Recorder
from gsfmu.master.slave import STATUS, CosimError, FakeSlave, Slave, SlaveProtocol

__all__ = ["AtStepLimit", "CosimError", "Connection", "ErrorControlled", "Execution", "FakeSlave", "FixedStep",
           "InputExtrapolationControlled", "Progress", "Recorder", "Replay", "SCHEMES", "STATUS", "Slave",
           "SlaveProtocol", "Statistics", "Step"]
