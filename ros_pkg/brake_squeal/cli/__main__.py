"""``python -m brake_squeal.cli ...``: the ``brake-squeal`` command line (see :mod:`brake_squeal.cli`).

Owns: nothing but the call. May import: :mod:`brake_squeal.cli`.
"""

import sys

from brake_squeal.cli import main

sys.exit(main())
