"""Scoring controllers: the battery of runs, the scorecard, and tuning (objective, study,
outputs)."""
