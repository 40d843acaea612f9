"""`python -m pipeline` is the same as the `camloop` command."""
import sys

from pipeline.cli.main import main

if __name__ == "__main__":
    sys.exit(main())
