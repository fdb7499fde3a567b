"""MCAP recordings in the ROS 2 profile, without ROS.

Owns: the writer (``writer``), the damage-tolerant reader (``reader``), the node run
recording (``recorder``), offline re-simulation (``resimulate``), the
analysis report (``report``), a run cut into brake applications (``applications``), a
rig recording's microphone scored against the model (``measured``) and the virtual rig
recorded offline (``rig``).

May import: the core, ``sim``, ``mcap``; never rclpy, ``ros`` or ``cli``.
"""
