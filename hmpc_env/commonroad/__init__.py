"""CommonRoad scenarios in hmpc (the ``commonroad`` extra): the reader, the replayed traffic,
the solution files and the drivability checker, and ``hmpc commonroad``.

- :mod:`~hmpc_env.commonroad.network`: a lanelet network as hmpc's ``LaneNetwork``;
- :mod:`~hmpc_env.commonroad.scenario`: a file read once, its planning problem, route and obstacles;
- :mod:`~hmpc_env.commonroad.replay`: recorded obstacles as highway-env vehicles;
- :mod:`~hmpc_env.commonroad.solution`: hmpc's state as a KS state, solution files, the checker;
- :mod:`~hmpc_env.commonroad.command`: the ``hmpc commonroad`` subcommand.

Importing this package imports nothing of CommonRoad; the modules that need it do.
"""
