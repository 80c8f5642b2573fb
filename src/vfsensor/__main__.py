"""``python -m vfsensor``: the vfsensor command."""

import sys

from vfsensor.cli import main

sys.exit(main())
