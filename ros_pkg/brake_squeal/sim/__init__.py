"""The real-time engine without ROS.

Owns: the engine (``engine``: one step in two halves, ``assess`` then ``advance``), the
one output path (``outputs``: a step's outputs encoded in one order, for every driver),
its settings (``config``), the one topic table (``topics``), CDR codecs (``cdr``), the
inputs and their gating (``inputs``), the Ydot window (``window``), the compiled assembly
of a step's states (``state_kernels``), the risk classifier
and monitor (``risk``, ``monitor``), the content of the output messages (``messages``),
health statuses as pure functions (``health``), the bench profiles (``profiles``), the
rig microphone (``microphone``), the live scorecard of predicted against measured
(``scorecard``) and the virtual rig (``rig``: a truth bank played through a schedule as the
rig's sensors and microphone report it).
Batch work that uses the engine's classifier is :mod:`brake_squeal.batch`.

May import: the core; never ROS, MCAP, ``bag``, ``ros`` or ``cli``.
"""
