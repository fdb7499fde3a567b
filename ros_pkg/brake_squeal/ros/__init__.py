"""Everything that imports rclpy or generated messages.

Owns: the node (``node``), its message objects (``messages``), ``/diagnostics``
(``diagnostics``), the recorder, replay, the bench publisher (``bench``), the
monitor, the node benchmark and its drivers (``drivers``), rclpy helpers (``util``)
and the benchmark runner behind ``scripts/bench`` (``benchmarks``).

May import: rclpy, the messages, the core, ``sim``, ``bag``; never ``cli``.
"""
