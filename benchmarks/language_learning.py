"""Benchmark: lexicon learning (thesis 4.3) and the MIL estimator on MUSK1.

    python benchmarks/language_learning.py [--quick]

1. Learning time against corpus size (270 to 27,000 samples). The 270-sample corpus is
   the simulated teacher's (features written exactly, no rendering); the larger ones are
   its samples drawn with replacement, because the teacher's feature writer takes about
   10 ms per scene, which would dominate the benchmark at 27,000 samples.
2. On teacher corpora of the thesis's size (several seeds): positive instances isolated by
   the MIL EM and content words grounded in their true channel.
3. MUSK1 (../shared/data/musk1): bag accuracy with bag-level 10-fold cross-validation
   repeated 5 times (stratified folds that split bags, never instances), ours
   (``MILGaussian``: the thesis's M-step, the soft M-step, and EM-DD, ``m_step="dd"``,
   whose M-step fits the diagonal Gaussian concept against the negative instances) beside scikit-learn baselines on bag-level features (mean, min, max of
   the instances) and misvm's mi-SVM / MI-SVM where misvm imports (``pip install misvm``
   in a throwaway environment; it is not a dependency), and beside the published table.

Goals (issue #4): positive instances isolated > 95 %; every content word grounded in its
true channel; MUSK1 >= 88 %; thesis-sized corpus learned < 5 s.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
import warnings
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # tiny matrices: threads only cost time

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("MIRRORSIM_SHARED_DATA", ROOT.parent / "shared" / "data"))

PUBLISHED = {
    "Diverse Density": 88.0,
    "EM-DD": 84.8,
    "mi-SVM": 87.4,
    "MI-SVM": 77.9,
    "Citation-kNN": 90.3,
    "miGraph": 90.0,
    "mi-Net": 88.9,
}


def teacher_corpus(seed: int, size: int = 266):
    from mirrorsim.io import read_json
    from mirrorsim.language.corpus import read_corpus
    from mirrorsim.language.teacher import TeacherParams, write_lesson

    folder = Path(tempfile.mkdtemp(prefix=f"mirrorsim-teacher-{seed}-"))
    paths = write_lesson(
        folder, np.random.default_rng(seed), TeacherParams(n_samples=size), images=False
    )
    return read_corpus(paths["corpus"], truth=paths["truth"]), read_json(paths["truth"])


def timing(sizes, repeats: int) -> list[tuple[int, float]]:
    from mirrorsim.language.features import Corpus
    from mirrorsim.language.lexicon import learn_lexicon

    base, _ = teacher_corpus(100, 270)
    rng = np.random.default_rng(0)
    rows = []
    for n in sizes:
        idx = np.arange(len(base)) if n <= len(base) else rng.integers(len(base), size=n)
        corpus = Corpus(tuple(base.samples[i] for i in idx))
        best = cpu = np.inf
        reps = repeats if n <= 3000 else 1
        for _ in range(reps):
            t0, c0 = time.perf_counter(), time.process_time()
            learn_lexicon(corpus)
            best = min(best, time.perf_counter() - t0)
            cpu = min(cpu, time.process_time() - c0)
        rows.append((len(corpus), best))
        print(
            f"  {len(corpus):>6} samples: {best:7.2f} s wall, {cpu:7.2f} s CPU (best of {reps})",
            flush=True,
        )
    return rows


def teacher_quality(seeds) -> tuple[float, int, int, list[str]]:
    from mirrorsim.language.evaluation import isolation_rate
    from mirrorsim.language.lexicon import learn_lexicon

    hits = total = right = content_n = 0
    wrong: list[str] = []
    for seed in seeds:
        corpus, truth = teacher_corpus(seed)
        lex, rep = learn_lexicon(corpus, return_report=True)
        iso, n = isolation_rate(corpus, rep)
        hits += iso * n
        total += n
        m = truth["meanings"]
        content = [w for w in corpus.vocabulary() if m.get(w, {}).get("channel")]
        ok = [w for w in content if lex.word_class(w) == m[w]["channel"]]
        right += len(ok)
        content_n += len(content)
        wrong += [f"seed {seed}: {w}->{lex.word_class(w)}" for w in content if w not in ok]
        print(
            f"  seed {seed}: isolated {100 * iso:5.1f} % of {n} bags; {len(ok)}/{len(content)} content words right",
            flush=True,
        )
    return hits / total, right, content_n, wrong


def _bag_features(bags):
    return np.stack([np.concatenate([b.mean(0), b.min(0), b.max(0)]) for b in bags])


def musk1(folds: int, repeats: int) -> dict[str, float]:
    from sklearn.ensemble import RandomForestClassifier
    from sklearn.linear_model import LogisticRegression
    from sklearn.model_selection import StratifiedKFold
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler
    from sklearn.svm import SVC

    from mirrorsim.language.mil import MILGaussian, read_musk1

    bags, y, _ = read_musk1(DATA / "musk1" / "musk1.data")
    feats = _bag_features(bags)
    methods = {
        "ours: MILGaussian (diag, EM, thesis M-step)": lambda r: MILGaussian(
            random_state=r, reg_covar=0.1
        ),
        "ours: MILGaussian (diag, soft M-step)": lambda r: MILGaussian(
            random_state=r, reg_covar=0.1, m_step="soft"
        ),
        "ours: MILGaussian (EM-DD M-step, 40 starts)": lambda r: MILGaussian(
            random_state=r, reg_covar=0.1, m_step="dd", n_init=40
        ),
        "sklearn: logistic regression on bag mean/min/max": lambda r: make_pipeline(
            StandardScaler(), LogisticRegression(C=0.1, max_iter=2000)
        ),
        "sklearn: RBF SVM on bag mean/min/max": lambda r: make_pipeline(
            StandardScaler(), SVC(C=10.0, gamma="scale")
        ),
        "sklearn: random forest on bag mean/min/max": lambda r: RandomForestClassifier(
            300, random_state=r
        ),
    }
    try:
        import misvm  # type: ignore[import-not-found]

        methods["misvm: mi-SVM (RBF)"] = lambda r: (
            "misvm",
            misvm.miSVM(kernel="rbf", C=1.0, max_iters=20, verbose=False),
        )
        methods["misvm: MI-SVM (RBF)"] = lambda r: (
            "misvm",
            misvm.MISVM(kernel="rbf", C=1.0, max_iters=20, verbose=False),
        )
    except ImportError:
        print(
            "  misvm does not import here (pip install misvm in a separate environment to compare it)"
        )
    acc: dict[str, list[float]] = {k: [] for k in methods}
    for rep in range(repeats):
        for tr, te in StratifiedKFold(folds, shuffle=True, random_state=rep).split(feats, y):
            for name, make in methods.items():
                est = make(rep)
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    if name.startswith("ours"):
                        est.fit([bags[i] for i in tr], y[tr])
                        pred = est.predict([bags[i] for i in te])
                    elif isinstance(est, tuple):
                        m = est[1]
                        m.fit([bags[i] for i in tr], 2.0 * y[tr] - 1.0)
                        pred = (np.sign(m.predict([bags[i] for i in te])) > 0).astype(int)
                    else:
                        est.fit(feats[tr], y[tr])
                        pred = est.predict(feats[te])
                acc[name].append(float(np.mean(pred == y[te])))
    return {k: 100 * float(np.mean(v)) for k, v in acc.items()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer sizes, seeds and repeats")
    args = ap.parse_args(argv)
    quick = args.quick
    print("1. learning time against corpus size")
    sizes = [270, 2700] if quick else [270, 2700, 27000]
    rows = timing(sizes, repeats=1 if quick else 3)
    print("2. teacher corpora of the thesis's size")
    iso, right, n_content, wrong = teacher_quality(range(2 if quick else 5))
    musk = {}
    if (DATA / "musk1" / "musk1.data").is_file():
        print(f"3. MUSK1, bag-level {10}-fold CV x {2 if quick else 5}")
        musk = musk1(10, 2 if quick else 5)
        ours = max(v for k, v in musk.items() if k.startswith("ours"))
        for k, v in sorted(musk.items(), key=lambda kv: -kv[1]):
            print(f"  {k:<52} {v:5.1f} %   ratio to ours {v / ours:5.2f}")
        for k, v in PUBLISHED.items():
            print(f"  published {k:<42} {v:5.1f} %   ratio to ours {v / ours:5.2f}")
    else:
        print(f"3. MUSK1 skipped: {DATA / 'musk1'} is absent")
    t270 = rows[0][1]
    print("\ngoals")
    print(
        f"  positive instances isolated > 95 %: {100 * iso:.1f} % -> {'met' if iso > 0.95 else 'NOT met'}"
    )
    print(
        f"  content words grounded in their true channel: {right}/{n_content} -> "
        f"{'met' if right == n_content else 'NOT met'}"
        + (f" ({'; '.join(wrong)})" if wrong else "")
    )
    if musk:
        ours = max(v for k, v in musk.items() if k.startswith("ours"))
        print(f"  MUSK1 bag accuracy >= 88 %: {ours:.1f} % -> {'met' if ours >= 88 else 'NOT met'}")
    print(
        f"  thesis-sized corpus learned < 5 s: {t270:.2f} s -> {'met' if t270 < 5 else 'NOT met'}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
