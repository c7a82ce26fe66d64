"""``python -m granjax``: the ``granjax`` command line (:func:`granjax.cli.main`)."""

import sys

from granjax.cli import main

if __name__ == "__main__":
    sys.exit(main())
