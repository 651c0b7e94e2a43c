"""Perception (thesis Table 4.1): accuracy and time per 640x480 image, ours against plain OpenCV.

    python benchmarks/perception.py [--quick] [--seed S] [--threads N]

Images: random scenes of 3-5 coloured shapes (circle, square, rectangle, triangle, ellipse;
six colours; two sizes) drawn by ``mirrorsim.sim.shapes_render`` with random lighting
(gain, gradient, vignetting), table texture, soft shadows and sensor noise.

* mirrorsim: :func:`mirrorsim.language.perception.perceive` (robust table model, shadow-
  tolerant segmentation, deformable superellipse by a compiled Levenberg-Marquardt, colour
  relative to the table).
* peer "plain OpenCV": the textbook pipeline: Otsu threshold of the HSV saturation, opening,
  external contours, ``cv2.fitEllipse`` for the aspect, ``cv2.approxPolyDP`` vertex count for
  corners, mean raw RGB.

Both classify each object's shape with a fixed rule on their own descriptors and its colour
by the nearest of the six reference colours (scaled as each pipeline reports colour).
Also: the superellipse fit, compiled LM against ``scipy.optimize.least_squares`` on the
same residuals from the same starts (time and final cost).

Times are per image, CPU time of this process with ``--threads`` threads (default 1), so
that they do not depend on the machine's load; wall time is printed beside.
Goals (issue #4, "about a millisecond per 640x480 image"): at most 10 ms CPU per image;
shape and colour accuracy at least 95 %; objects found at least 99 %.
"""

from __future__ import annotations

import argparse
import os
import sys
import time


def _parse(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="20 images instead of 100")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=1)
    return p.parse_args(argv)


def main(argv=None) -> int:
    args = _parse(sys.argv[1:] if argv is None else argv)
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
        os.environ[var] = str(args.threads)
    import cv2
    import numpy as np

    cv2.setNumThreads(args.threads)
    from mirrorsim.language.perception import (
        TABLE_WHITE,
        _lm_nb,
        _subsample,
        fit_superellipse,
        perceive,
        superellipse_residuals,
    )
    from mirrorsim.language.scene import COLOURS, SceneSpec, random_scene, render_scene
    from mirrorsim.sim.shapes_render import RenderParams

    rng = np.random.default_rng(args.seed)
    n_img = 20 if args.quick else 100
    scenes = [random_scene(rng, SceneSpec()) for _ in range(n_img)]
    images = [render_scene(s, rng) for s in scenes]
    names = list(COLOURS)
    ref_raw = np.array([COLOURS[c] for c in names])
    ref_ours = ref_raw * TABLE_WHITE / max(RenderParams().table_rgb)

    def classify_ours(o):
        aspect, eps, taper, _ = o["shape"]
        if taper > 0.4:
            return "triangle"
        if aspect > 0.8:
            return "circle" if eps > 0.6 else "square"
        return "ellipse" if eps > 0.6 else "rectangle"

    def plain_opencv(img):
        hsv = cv2.cvtColor(img, cv2.COLOR_RGB2HSV)
        _, mask = cv2.threshold(hsv[..., 1], 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, np.ones((5, 5), np.uint8))
        cnts, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        out = []
        for c in cnts:
            if cv2.contourArea(c) < 4e-4 * mask.size or len(c) < 5:
                continue
            m = cv2.moments(c)
            cx, cy = m["m10"] / m["m00"], m["m01"] / m["m00"]
            (_, _), (d1, d2), _ = cv2.fitEllipse(c)
            aspect = min(d1, d2) / max(d1, d2)
            nv = len(cv2.approxPolyDP(c, 0.04 * cv2.arcLength(c, True), True))
            if nv == 3:
                kind = "triangle"
            elif nv == 4:
                kind = "square" if aspect > 0.8 else "rectangle"
            else:
                kind = "circle" if aspect > 0.8 else "ellipse"
            one = np.zeros(mask.shape, np.uint8)
            cv2.drawContours(one, [c], -1, 255, cv2.FILLED)
            col = np.asarray(cv2.mean(img, mask=one)[:3]) / 255
            out.append(((cx, cy), kind, col))
        return out

    def score(found, scene, get):
        hit = shape_ok = col_ok = 0
        err = []
        for obj in scene.objects:
            if not found:
                continue
            cents = np.array([get(f)[0] for f in found])
            d = np.hypot(*(cents - obj.center).T)
            j = int(np.argmin(d))
            if d[j] > 0.5 * obj.radius:
                continue
            hit += 1
            err.append(d[j])
            _, kind, col, ref = get(found[j])
            shape_ok += kind == obj.kind
            col_ok += names[int(np.argmin(np.linalg.norm(ref - col, axis=1)))] == obj.colour
        return hit, shape_ok, col_ok, err

    perceive(images[0])  # compile / load the numba cache outside the timing
    res = {}
    for name, fn, get in (
        ("mirrorsim", perceive, lambda o: (o.centroid, classify_ours(o), o["colour"], ref_ours)),
        ("plain OpenCV", plain_opencv, lambda f: (np.asarray(f[0]), f[1], f[2], ref_raw)),
    ):
        c0, w0 = time.process_time(), time.perf_counter()
        outs = [fn(im) for im in images]
        cpu, wall = (
            (time.process_time() - c0) / n_img * 1e3,
            (time.perf_counter() - w0) / n_img * 1e3,
        )
        tot = sum(len(s.objects) for s in scenes)
        hits = shapes = cols = 0
        errs = []
        for o, s in zip(outs, scenes, strict=True):
            h, sh, co, e = score(list(o), s, get)
            hits, shapes, cols = hits + h, shapes + sh, cols + co
            errs += e
        res[name] = dict(
            cpu=cpu,
            wall=wall,
            found=hits / tot,
            shape=shapes / max(hits, 1),
            colour=cols / max(hits, 1),
            centroid=float(np.mean(errs)) if errs else float("nan"),
            extra=sum(max(len(o) - len(s.objects), 0) for o, s in zip(outs, scenes, strict=True)),
        )

    # hard lighting: twice the usual spread of gain, gradient, vignetting, texture, shadow
    hard_scenes = [
        random_scene(rng, SceneSpec(n_objects=(4, 7))) for _ in range(max(10, n_img // 4))
    ]
    hard_images = [render_scene(s, rng, variation=2.0) for s in hard_scenes]
    hard = {}
    for name, fn, get in (
        ("mirrorsim", perceive, lambda o: (o.centroid, classify_ours(o), o["colour"], ref_ours)),
        ("plain OpenCV", plain_opencv, lambda f: (np.asarray(f[0]), f[1], f[2], ref_raw)),
    ):
        outs = [list(fn(im)) for im in hard_images]
        tot = sum(len(s.objects) for s in hard_scenes)
        sc = [score(o, s, get) for o, s in zip(outs, hard_scenes, strict=True)]
        hits = sum(x[0] for x in sc)
        hard[name] = dict(
            found=hits / tot,
            extra=sum(
                max(len(o) - len(s.objects), 0) for o, s in zip(outs, hard_scenes, strict=True)
            ),
            shape=sum(x[1] for x in sc) / max(hits, 1),
            colour=sum(x[2] for x in sc) / max(hits, 1),
        )

    # the superellipse fit: compiled LM against scipy on the same residuals and starts
    from scipy.optimize import least_squares

    from mirrorsim.language.perception import segment

    contours = [c for im in images[: min(n_img, 20)] for c in segment(im).contours]
    t_ours = t_scipy = 0.0
    cost_ratio = []
    lo = np.array([-np.inf, -np.inf, -np.inf, 0.5, 0.5, 0.1, -1.0, -1.0])
    for cnt in contours:
        pts = np.ascontiguousarray(_subsample(cnt.astype(float) + 0.5, 32))
        c0 = time.process_time()
        fit_superellipse(cnt.astype(float) + 0.5)  # the default: stops at a good enough start
        t_ours += time.process_time() - c0
        sup = fit_superellipse(cnt.astype(float) + 0.5, accept_rms=0.0)  # all starts, as scipy
        q = np.array([*sup.center, sup.angle, sup.ax, sup.ay, sup.eps, sup.t, sup.b])
        ours_cost = 0.5 * float(np.sum(superellipse_residuals(q, pts, 0.3) ** 2))
        hi = np.array(
            [
                np.inf,
                np.inf,
                np.inf,
                20 * max(sup.ax, sup.ay),
                20 * max(sup.ax, sup.ay),
                1.2,
                1.0,
                1.0,
            ]
        )
        c0 = time.process_time()
        best = np.inf
        for q0 in _starts(pts, np):
            r = least_squares(superellipse_residuals, np.clip(q0, lo + 1e-6, hi - 1e-6), bounds=(lo, hi),
                              args=(pts, 0.3))  # fmt: skip
            best = min(best, r.cost)
        t_scipy += time.process_time() - c0
        cost_ratio.append(ours_cost / max(best, 1e-12))
    _ = _lm_nb
    n_c = max(len(contours), 1)

    a, b = res["mirrorsim"], res["plain OpenCV"]
    print(
        f"perception on {n_img} rendered 640x480 scenes ({args.threads} thread(s)); ratio = ours / peer"
    )
    print(f"{'':22s}{'mirrorsim':>12s}{'plain OpenCV':>14s}{'ratio':>8s}")
    for key, label, fmt in (
        ("cpu", "CPU ms / image", "{:.2f}"),
        ("wall", "wall ms / image", "{:.2f}"),
        ("found", "objects found", "{:.1%}"),
        ("extra", "spurious objects", "{:d}"),
        ("centroid", "centroid error px", "{:.2f}"),
        ("shape", "shape correct", "{:.1%}"),
        ("colour", "colour correct", "{:.1%}"),
    ):
        ratio = a[key] / b[key] if b[key] else float("nan")
        print(f"{label:22s}{fmt.format(a[key]):>12s}{fmt.format(b[key]):>14s}{ratio:>8.2f}")
    print(f"hard lighting (variation 2, {len(hard_images)} scenes of 4-7 objects):")
    for key, label, fmt in (
        ("found", "objects found", "{:.1%}"),
        ("extra", "spurious objects", "{:d}"),
        ("shape", "shape correct", "{:.1%}"),
        ("colour", "colour correct", "{:.1%}"),
    ):
        a2, b2 = hard["mirrorsim"][key], hard["plain OpenCV"][key]
        ratio = a2 / b2 if b2 else float("nan")
        print(f"{label:22s}{fmt.format(a2):>12s}{fmt.format(b2):>14s}{ratio:>8.2f}")
    print(f"superellipse fit on {len(contours)} contours: compiled LM {t_ours / n_c * 1e3:.2f} ms (default, early stop), "
          f"scipy least_squares {t_scipy / n_c * 1e3:.2f} ms (ratio {t_ours / max(t_scipy, 1e-12):.3f}); "
          f"final cost ours (all 3 starts) / scipy (same 3 starts): median {np.median(cost_ratio):.3f}, max {np.max(cost_ratio):.3f}")  # fmt: skip
    goals = [
        ("CPU time per image <= 10 ms", a["cpu"] <= 10.0, f"{a['cpu']:.1f} ms"),
        ("shape accuracy >= 95 %", a["shape"] >= 0.95, f"{a['shape']:.1%}"),
        ("colour accuracy >= 95 %", a["colour"] >= 0.95, f"{a['colour']:.1%}"),
        ("objects found >= 99 %", a["found"] >= 0.99, f"{a['found']:.1%}"),
    ]
    for label, met, value in goals:
        print(f"goal {label}: {'met' if met else 'NOT met'} ({value})")
    return 0


def _starts(pts, np):
    """The three starts fit_superellipse uses (moments, 45 degrees squarer, apex)."""
    c = pts.mean(axis=0)
    evals, evecs = np.linalg.eigh(np.cov((pts - c).T))
    semi = np.sqrt(np.maximum(2.0 * evals, 1.0))
    th0 = float(np.arctan2(evecs[1, 1], evecs[0, 1]))
    dist = np.hypot(*(pts - c).T)
    far = pts[np.argmax(dist)] - c
    th_apex = float(np.arctan2(far[1], far[0])) - np.pi / 2
    r = float(dist.mean())
    return [
        np.array([c[0], c[1], th0, semi[1], semi[0], 1.0, 0.0, 0.0]),
        np.array([c[0], c[1], th0 + np.pi / 4, 0.85 * semi[1], 0.85 * semi[0], 0.4, 0.0, 0.0]),
        np.array([c[0], c[1], th_apex, 0.9 * r, 0.75 * r, 0.3, -0.9, 0.0]),
    ]


if __name__ == "__main__":
    sys.exit(main())
