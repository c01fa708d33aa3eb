"""The reference side of the libsvm cross-check (README, "Cross-check against libsvm").

    hypodagger demos --out runs/out/demos.libsvm
    python3 examples/fit_sklearn.py runs/out/demos.b8.libsvm runs/out/demos.be.libsvm
    cargo run --release --example fit_libsvm -- runs/out/demos.b8.libsvm

Fits scikit-learn's SVC (libsvm) with the table's hyper-parameters on exactly
the exported training sets and prints the training accuracy and fit time.
"""
import sys
import time

import sklearn
from sklearn.datasets import load_svmlight_file
from sklearn.svm import SVC

for path in sys.argv[1:]:
    X, y = load_svmlight_file(path)
    X = X.toarray()
    t = time.perf_counter()
    m = SVC(C=1.0, gamma=2.0, class_weight="balanced").fit(X, y)
    dt = time.perf_counter() - t
    print(f"{path}: scikit-learn {sklearn.__version__} SVC training accuracy {m.score(X, y):.4f}, "
          f"fit {dt:.2f} s, {len(y)} samples")
