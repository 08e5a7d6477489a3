"""``python -m radiance.cli``: the ``radiance`` command."""

import sys

from radiance.cli import main

sys.exit(main())
