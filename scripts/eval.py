"""`python scripts/eval.py RUN ...`: the course's spelling of `radiance render`."""
import sys

from radiance.cli import main

sys.exit(main(["render", *sys.argv[1:]]))
