"""Trains the default platform's FK initializers and writes them to models/initializers/.

    python scripts/train_initializers.py            # train svr + mlp with the defaults
    python scripts/train_initializers.py --cv       # first cross-validate the SVR grid

--cv runs K-fold cross-validation of the shared SVR hyper-parameters (gamma, C, epsilon) over a
grid, scoring the RMS position error (mm) of the predicted pose on the held-out folds, and
writes the table to models/initializers/svr_cross_validation.json. The defaults in
gsp_drake.kinematics.initializers.SvrParameters are the most accurate setting of that table whose
expected training time stays within --budget seconds (default 60 s, the time the default
initializer may take to train); tests/test_initializers.py checks that they agree.
"""

import argparse
import itertools
import json
import time

import numpy as np
from sklearn.model_selection import KFold
from sklearn.svm import SVR

from gsp_drake.geometry import GspGeometry
from gsp_drake.kinematics import Workspace, pose_from_dual_quaternion
from gsp_drake.kinematics.initializers import (
    SHIPPED_DIR,
    MlpInitializer,
    SvrInitializer,
    SvrParameters,
    shipped_path,
    training_data,
)


def cross_validate(geometry, workspace, samples, folds, grid, seed=0):
    X, Y = training_data(geometry, workspace, samples, seed)
    rows = []
    for gamma, C, epsilon in grid:
        errors, seconds = [], 0.0
        for train, test in KFold(folds, shuffle=True, random_state=seed).split(X):
            x_mean, x_scale = X[train].mean(0), X[train].std(0)
            y_mean, y_scale = Y[train].mean(0), Y[train].std(0)
            Xs = (X - x_mean) / x_scale
            Ys = (Y - y_mean) / y_scale
            start = time.perf_counter()
            pred = np.column_stack([
                SVR(kernel="rbf", gamma=gamma, C=C, epsilon=epsilon, cache_size=500)
                .fit(Xs[train], Ys[train, k]).predict(Xs[test]) for k in range(8)])
            seconds += time.perf_counter() - start
            p_pred, _ = pose_from_dual_quaternion(pred * y_scale + y_mean)
            p_true, _ = pose_from_dual_quaternion(Y[test])
            errors.append(np.sum((p_pred - p_true) ** 2, axis=1))
        rms_mm = 1e3 * float(np.sqrt(np.mean(np.concatenate(errors))))
        rows.append(dict(gamma=gamma, C=C, epsilon=epsilon, cv_rms_position_mm=rms_mm,
                         fit_seconds_per_fold=seconds / folds))
        print(json.dumps(rows[-1]), flush=True)
    return rows


def main():
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cv", action="store_true", help="cross-validate the SVR grid first")
    parser.add_argument("--cv-samples", type=int, default=SvrParameters().samples)
    parser.add_argument("--folds", type=int, default=3)
    parser.add_argument("--budget", type=float, default=60.0,
                        help="largest expected training time (s) of the chosen setting")
    args = parser.parse_args()
    geometry, workspace = GspGeometry.default(), Workspace()
    if args.cv:
        grid = list(itertools.product([0.005, 0.01, 0.02], [10.0, 100.0, 300.0],
                                      [1e-3, 1e-2]))
        grid += [(0.01, 1000.0, 1e-3)]
        rows = cross_validate(geometry, workspace, args.cv_samples, args.folds, grid)
        # The most accurate setting whose full training is expected to fit the budget: libsvm's
        # time grows about as n^2 and a fold trains on (folds - 1) / folds of the samples.
        growth = (args.folds / (args.folds - 1)) ** 2
        for row in rows:
            row["expected_training_seconds"] = row["fit_seconds_per_fold"] * growth
        affordable = [row for row in rows if row["expected_training_seconds"] <= args.budget]
        best = min(affordable or rows, key=lambda row: row["cv_rms_position_mm"])
        out = dict(samples=args.cv_samples, folds=args.folds, workspace=workspace.__dict__,
                   budget_seconds=args.budget, best=best, table=rows)
        SHIPPED_DIR.mkdir(parents=True, exist_ok=True)
        (SHIPPED_DIR / "svr_cross_validation.json").write_text(json.dumps(out, indent=1) + "\n")
        print("best:", best)
    for cls in (SvrInitializer, MlpInitializer):
        initializer = cls.train(geometry, workspace)  # with the defaults the table chose
        initializer.save(shipped_path(cls.name))
        print(f"{cls.name}: trained in {initializer.info['training_seconds']:.1f} s -> "
              f"{shipped_path(cls.name)}")


if __name__ == "__main__":
    main()
