"""A CPU hog for tests/test_faults.py (no ROS): spins until killed.

Command line: ``python tests/drivers/busy.py`` (``fault_tools.start_hog`` pins it and sets
its niceness).
"""

while True:
    pass
