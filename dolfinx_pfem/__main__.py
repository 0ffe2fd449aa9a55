"""``python -m dolfinx_pfem``: the same as the ``dolfinx-pfem`` command."""

import sys

from dolfinx_pfem.cli import main

if __name__ == "__main__":
    sys.exit(main())
