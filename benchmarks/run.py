"""Benchmark runner script: the same code as ``coordplan bench`` (see ``--help``).

    python benchmarks/run.py --scaling --repeats 3 --out benchmarks/results
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from coordplan.cli import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main(["bench", *sys.argv[1:]]))
