"""Everything that imports rclpy or generated messages.

Owns: the node (``node``), its message objects (``msg_objects``), ``/diagnostics``
(``diagnostics``), the topic recorder (``topic_recorder``), replay (``replay``), the
bench publisher (``bench_publisher``), the output monitor (``output_monitor``), the
node latency benchmark and the programs it runs (``node_latency``,
``bench_programs``), rclpy helpers (``util``), the benchmark runner behind
``scripts/bench`` (``benchmarks``) and the Foxglove bridge (``foxglove_bridge``, its
ROS-free parts in ``foxglove_protocol``).

May import: rclpy, the messages, the core, ``sim``, ``bag``; never ``cli``.
"""
