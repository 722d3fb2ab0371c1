"""Run data: a run tick by tick and its metrics, whoever made it.

- :mod:`~swarm.rundata.trace`: :class:`~swarm.rundata.trace.Trace`, each robot's poses and
  inputs and each link's errors on the run's time grid;
- :mod:`~swarm.rundata.metrics`: the metrics document (docs/design.md section 5) from a
  trace: tolerances, settle time, tail RMS;
- :mod:`~swarm.rundata.outcome`: what a document says of its run (kept the formation, worst
  tail RMS).

The simulators (``swarm.sim``) produce traces, the analysis of a recording
(``swarm.analysis``) rebuilds them; neither side needs the other. Only numpy here.
"""
