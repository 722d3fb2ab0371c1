"""Studies: many simulator runs made into a report, as library code with a command.

Each study computes its results in functions of its own (configs in, metrics documents and
arrays out) and renders them apart (:mod:`swarm.study.markdown`, :mod:`swarm.study.figures`),
so that the computing can be tested on small cases and the report stays one function's output.

- :mod:`swarm.study.reproduce`: the paper's experiments and their robustness studies
  (``swarm study reproduce``, ``tools/reproduce`` for docs/reproduction.md).
- :mod:`swarm.study.chainstudy`: how formation errors grow with depth along a chain
  (``swarm study chain``, ``tools/chain-study`` for docs/chain-study.md).

Nothing here is imported by the layers below (``lint-imports``); importing this package loads
no numpy, so that :mod:`swarm.study.pinned` can run before it.
"""
