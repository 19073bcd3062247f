"""`python -m policies` is the `policies` command."""

import sys

from policies.cli import main

sys.exit(main())
