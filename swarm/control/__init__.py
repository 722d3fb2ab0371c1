"""Formation control laws and input limits. Pure mathematics: no I/O.

One law a module (:mod:`~swarm.control.iol`, :mod:`~swarm.control.linearized`,
:mod:`~swarm.control.lqr`, :mod:`~swarm.control.ll`) and :mod:`~swarm.control.saturation`;
import from them: the package re-exports nothing.
"""
