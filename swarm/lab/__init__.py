"""The swarm in separate network stacks: a lab of network namespaces on one bridge.

- :mod:`~swarm.lab.netns`: namespaces, the bridge, veth pairs with addresses on a private
  /24, running commands inside, cleanup on every path and of dead labs' leftovers;
- :mod:`~swarm.lab.filter`: nftables loss and partitions on the bridge, with counters;
- :mod:`~swarm.lab.lab`: a formation's ``swarm`` processes (routers, robots, recorder,
  starter) in their namespaces, marks of what was done when, the analysis at the end;
- :mod:`~swarm.lab.formations`, :mod:`~swarm.lab.measure`: formations built for scenarios,
  figures from recordings;
- :mod:`~swarm.lab.scenarios`: the named scenarios of ``tools/netlab`` and the tests.

No Zenoh here: the lab drives ``swarm`` commands as processes and reads their outputs. It
sits at the top of the stack, beside ``cli`` (it imports config, wire, net.keys, node.plan,
rundata, record and analysis; nothing in the package imports it, only tools/ and tests/).
"""
