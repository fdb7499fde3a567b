"""Everything that imports rclpy or generated messages.

Owns: the node, in parts with one job each: its entry points (``node``), the plain and
the managed node (``plain_node``, ``lifecycle_node``), what both share (``node_core``:
set-up, teardown, recording, diagnostics), its parameters (``node_parameters``) and their
lock (``parameter_lock``), its real-time thread (``tick_loop``: wait, take, step, emit),
its measured side (``measured_side``: microphone, temperature, MeasuredNoise) and the one
wrapper of rclpy's private API (``rcl_adapter``); its message objects
(``msg_objects``), ``/diagnostics``
(``diagnostics``), the topic recorder (``topic_recorder``), replay (``replay``), the
bench publisher (``bench_publisher``), the virtual rig live (``virtual_rig``), the output
monitor (``output_monitor``), the
node latency benchmark and the programs it runs (``node_latency``,
``bench_programs``), rclpy helpers (``util``), the benchmark runner behind
``scripts/bench`` (``benchmarks``, its scaling table in ``bench_scaling``) and the Foxglove bridge (``foxglove_bridge``, its
capabilities in ``foxglove_parameters`` and ``foxglove_client_publish``, its ROS-free
parts in ``foxglove_protocol``).

May import: rclpy, the messages, the core, ``sim``, ``bag``; never ``cli``.
"""
