"""Driver programs that tools start as separate processes (``python -m brake_squeal.ros.bench_programs.X``).

Each module is a small program with a ``main(argv)`` and a command-line contract written
in its docstring; it prints its result as one JSON line on stdout. They are real modules
(not strings written to temporary files) so that linters, coverage and the duplicate
finder see them.

Owns: the driver programs of the node benchmark.
May import: rclpy and the messages (each program runs in its own interpreter, on the
ROS_DOMAIN_ID and discovery settings of its environment), ``sim``, ``ros.util``; this
package's ``__init__`` itself imports nothing.

* ``echo_floor`` - an rclpy echo in the node's place: the latency floor of the
  node benchmark (no model, no integration);
* ``node_load`` - publishes the node's inputs at a fixed rate and measures the
  input-to-risk latency (the load driver of :func:`brake_squeal.ros.node_latency.bench_node`);
* ``wakeup_probe`` - how late short sleeps return (the machine's scheduling jitter;
  no rclpy).
"""
