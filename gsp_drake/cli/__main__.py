"""``python -m gsp_drake.cli``: the ``gsp-drake`` command."""

import sys

from gsp_drake.cli import main

sys.exit(main())
