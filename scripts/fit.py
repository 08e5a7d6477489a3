"""`python scripts/fit.py DATA --out RUN ...`: the course's spelling of `radiance fit`."""
import sys

from radiance.cli import main

sys.exit(main(["fit", *sys.argv[1:]]))
