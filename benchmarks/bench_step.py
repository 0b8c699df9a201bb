"""Full step vs gravity kernel at N = 1600 and 5052: ``python benchmarks/bench_step.py``.

The same as ``ringbox bench``; kept here so benchmarks/ holds every speed measurement.
"""

import sys

from ringbox.tools.bench import main

if __name__ == "__main__":
    main(quick="--quick" in sys.argv)
