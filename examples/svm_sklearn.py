"""The reference side of `hypodagger bench --only svm`: fit scikit-learn's
libsvm (SVC) and liblinear (LinearSVC, dual coordinate descent) on a
libsvm-format file with the settings hypodagger's SMO and DCD use, and print
the fit times as one JSON object.

    python3 examples/svm_sklearn.py FILE [SVC_REPS] [LINEAR_REPS]

SVC: C = 1, RBF gamma = 2, balanced class weights, tol 1e-3, 200 MB cache,
shrinking on (libsvm's defaults). LinearSVC: hinge loss, dual, C = 1,
balanced, tol 0.1 (liblinear's default for the dual), intercept as a
constant feature 1 (intercept_scaling = 1, liblinear's -B 1). Each fit is
timed SVC_REPS (default 3) or LINEAR_REPS (default 9) times; the medians are
printed. Training accuracy is
printed too, to check both sides fit the same problem.
"""
import json
import statistics
import sys
import time

import sklearn
from sklearn.datasets import load_svmlight_file
from sklearn.svm import SVC, LinearSVC


def timed(make, X, y, reps):
    times, model = [], None
    for _ in range(reps):
        m = make()
        t = time.perf_counter()
        m.fit(X, y)
        times.append(time.perf_counter() - t)
        model = m
    return statistics.median(times), model


def main():
    if len(sys.argv) < 2:
        sys.exit("usage: svm_sklearn.py FILE [SVC_REPS] [LINEAR_REPS]")
    reps = int(sys.argv[2]) if len(sys.argv) > 2 else 3
    linear_reps = int(sys.argv[3]) if len(sys.argv) > 3 else 9
    X, y = load_svmlight_file(sys.argv[1])
    X = X.toarray()
    svc_s, svc = timed(lambda: SVC(C=1.0, kernel="rbf", gamma=2.0, class_weight="balanced",
                                   tol=1e-3, cache_size=200, shrinking=True), X, y, reps)
    lin_s, lin = timed(lambda: LinearSVC(C=1.0, loss="hinge", dual=True, tol=0.1, class_weight="balanced",
                                         intercept_scaling=1.0, max_iter=1_000_000), X, y, linear_reps)
    print(json.dumps({
        "sklearn": sklearn.__version__,
        "rows": int(X.shape[0]), "dim": int(X.shape[1]),
        "svc_seconds": svc_s, "svc_accuracy": float(svc.score(X, y)), "svc_support": int(svc.n_support_.sum()),
        "linear_seconds": lin_s, "linear_accuracy": float(lin.score(X, y)),
    }))


if __name__ == "__main__":
    main()
