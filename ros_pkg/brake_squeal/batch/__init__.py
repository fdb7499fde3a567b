"""Batch work: many applications or parameter sets at once, in process or on Dask.

Owns: where batch work runs (``executor``: in process, an embedded or an external Dask
cluster), Monte-Carlo parameter studies (``study``) and the virtual noise dynamometer
(``dyno``: a schedule's applications through the node's classifier, in chunks), and
calibrating the model to rig recordings (``calibrate``: the free parameters and the
objective; ``calibrate_search``: the search and identifiability; ``calibrate_plots``: its
figures). The
result records and report of a noise matrix are the core's ``noise_report``.

May import: the core, ``sim.*``; never ROS, MCAP, ``bag``, ``ros`` or ``cli``.
"""
