"""``python -m mcu.rdpl``: the ``rdplc`` compiler."""

import sys

from mcu.rdpl.compiler import main

sys.exit(main())
