"""Makes the scorecard's reference rows: the paper's five controllers through the battery
(``gsp_drake/scoring/reference/scorecard_paper.csv``, shipped with the package).

    python scripts/make_score_reference.py [--workers 2] [--out results/score_reference]

The runs are kept under ``--out`` (so a second call resumes); the CSV is rewritten, its
columns the scorecard metrics' table (``gsp_drake.metrics.METRICS``), then read back and
checked against it.
"""

import argparse
import time
from pathlib import Path

from gsp_drake import files
from gsp_drake.paper.names import PAPER_CONTROLLERS
from gsp_drake.scoring import battery, scorecard


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--out", default="results/score_reference")
    args = parser.parse_args()
    start = time.perf_counter()
    cards = battery.run_battery(list(PAPER_CONTROLLERS), Path(args.out), workers=args.workers)
    scorecard.REFERENCE.parent.mkdir(parents=True, exist_ok=True)
    files.write_text(scorecard.REFERENCE, scorecard.csv_text([card.row for card in cards]))
    scorecard.read_reference()  # its columns and values checked against the table
    for card in cards:
        print(card.controller, card.row, card.failures or "")
    print(f"wrote {scorecard.REFERENCE} in {time.perf_counter() - start:.1f} s")


if __name__ == "__main__":
    main()
