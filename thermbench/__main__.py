"""``python -m thermbench``."""

import sys

from thermbench.cli.main import main

sys.exit(main())
