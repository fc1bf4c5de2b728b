"""Case 4, the forward-kinematics benchmark: the same as `gsp-drake fk-benchmark`.

    python scripts/fk_benchmark.py --points 2000 --out results
"""

import sys

from gsp_drake.cli import main

if __name__ == "__main__":
    sys.exit(main(["fk-benchmark", *sys.argv[1:]]))
