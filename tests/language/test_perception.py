"""Perception on images drawn independently of the package's renderer.

Two independent image sources: exact numpy rasterisation of analytic shapes (supersampled
inside/outside tests) and matplotlib patches on a photo-like textured table with a lighting
gradient, blur, shadows and JPEG compression. Recovered centroids, areas, colours and shape
classes must match within the tolerances below; the superellipse fit must recover known
parameters and agree with scipy's least_squares on the same residuals.
"""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from mirrorsim.language.features import ObjectFeatures, Superellipse, spatial_features
from mirrorsim.language.perception import (
    TABLE_WHITE,
    fit_superellipse,
    perceive,
    soft_clip,
    superellipse_points,
    superellipse_residuals,
)

CENTROID_TOL_PX = 1.5
AREA_RTOL = 0.12
COLOUR_ATOL = 0.04
FIT_ANGLE_TOL = 0.05  # rad
FIT_AXES_RTOL = 0.03
FIT_EPS_ATOL = 0.06

W, H = 640, 480


def classify(shape: np.ndarray) -> str:
    """A fixed rule on the shape channel (aspect, squareness, taper, bend)."""
    aspect, eps, taper, _ = shape
    if taper > 0.4:
        return "triangle"
    if aspect > 0.8:
        return "circle" if eps > 0.6 else "square"
    return "ellipse" if eps > 0.6 else "rectangle"


# ---------------------------------------------------------------- numpy rasteriser (independent)


def _inside(kind: str, x: np.ndarray, y: np.ndarray, cx, cy, r, ang) -> np.ndarray:
    c, s = np.cos(ang), np.sin(ang)
    u = c * (x - cx) + s * (y - cy)
    v = -s * (x - cx) + c * (y - cy)
    if kind == "circle":
        return u**2 + v**2 <= r**2
    if kind == "ellipse":
        return (u / r) ** 2 + (v / (0.5 * r)) ** 2 <= 1
    if kind == "square":
        return (np.abs(u) <= 0.8 * r) & (np.abs(v) <= 0.8 * r)
    if kind == "rectangle":
        return (np.abs(u) <= r) & (np.abs(v) <= 0.45 * r)
    if kind == "triangle":  # equilateral, circumradius r, apex up in the object frame
        inside = np.ones_like(u, bool)
        for k in range(3):
            a = -np.pi / 2 + k * 2 * np.pi / 3 + np.pi  # outward normals of the three edges
            inside &= np.cos(a) * u + np.sin(a) * v <= 0.5 * r
        return inside
    raise ValueError(kind)


def _area(kind: str, r: float) -> float:
    return {
        "circle": np.pi * r * r,
        "ellipse": np.pi * r * 0.5 * r,
        "square": (1.6 * r) ** 2,
        "rectangle": 2 * r * 0.9 * r,
        "triangle": 3 * np.sqrt(3) / 4 * r * r,
    }[kind]


def _raster_scene(rng: np.random.Generator, shapes, ss: int = 3):
    """Anti-aliased numpy drawing: coverage by ss x ss supersampling, then lighting and noise."""
    yy, xx = np.mgrid[0:H, 0:W].astype(float)
    table = np.array([0.55, 0.6, 0.65]) + rng.uniform(-0.05, 0.05, 3)  # a bluish-grey table
    img = np.ones((H, W, 3)) * table
    offs = (np.arange(ss) + 0.5) / ss
    for kind, (cx, cy), r, ang, col in shapes:
        x0, x1 = int(max(cx - r - 2, 0)), int(min(cx + r + 3, W))
        y0, y1 = int(max(cy - r - 2, 0)), int(min(cy + r + 3, H))
        cov = np.zeros((y1 - y0, x1 - x0))
        for oy in offs:
            for ox in offs:
                cov += _inside(kind, xx[y0:y1, x0:x1] + ox, yy[y0:y1, x0:x1] + oy, cx, cy, r, ang)
        cov /= ss * ss
        img[y0:y1, x0:x1] = (
            img[y0:y1, x0:x1] * (1 - cov[..., None]) + np.asarray(col) * cov[..., None]
        )
    light = 0.9 + 0.25 * (xx / W) - 0.1 * (yy / H)  # a strong left-to-right gradient
    img = img * light[..., None] + rng.normal(0, 0.015, img.shape)
    return np.clip(img * 255, 0, 255).astype(np.uint8), table


SHAPES = [
    ("circle", (120.0, 110.0), 40.0, 0.0, (0.85, 0.1, 0.1)),
    ("square", (300.0, 120.0), 35.0, 0.4, (0.1, 0.2, 0.8)),
    ("rectangle", (500.0, 130.0), 50.0, -0.3, (0.1, 0.6, 0.2)),
    ("triangle", (150.0, 330.0), 50.0, 0.2, (0.95, 0.85, 0.1)),
    ("ellipse", (420.0, 340.0), 60.0, 1.0, (0.6, 0.2, 0.7)),
]


def _match(objs, xy):
    d = [np.hypot(*(o.centroid - np.asarray(xy))) for o in objs]
    return objs[int(np.argmin(d))], min(d)


def test_numpy_rasterised_scene_recovers_objects(rng):
    img, table = _raster_scene(rng, SHAPES)
    objs = perceive(img)
    assert len(objs) == len(SHAPES)
    for kind, (cx, cy), r, _ang, col in SHAPES:
        o, d = _match(objs, (cx, cy))
        assert d < CENTROID_TOL_PX, (kind, d)
        assert_allclose(o["size"][0], _area(kind, r) / (W * H), rtol=AREA_RTOL, err_msg=kind)
        # colour constancy: reflectance relative to the table's brightest channel, times 0.6,
        # whatever the lighting gradient
        expected = np.clip(np.asarray(col) / table.max() * TABLE_WHITE, 0, 1)
        assert_allclose(o["colour"], expected, atol=COLOUR_ATOL, err_msg=kind)
        assert classify(o["shape"]) == kind, (kind, o["shape"])
        x0, y0, x1, y1 = o.bbox
        assert x0 <= cx <= x1 and y0 <= cy <= y1


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_numpy_rasterised_random_placements(seed):
    rng = np.random.default_rng(seed)
    shapes = []
    for k, kind in enumerate(["circle", "square", "rectangle", "triangle", "ellipse"]):
        cx = 80 + 120 * k + rng.uniform(-10, 10)
        cy = rng.uniform(100, 380)
        shapes.append(
            (
                kind,
                (cx, cy),
                rng.uniform(28, 45),
                rng.uniform(-np.pi, np.pi),
                tuple(rng.uniform(0, 0.4, 3)),
            )
        )
    img, _ = _raster_scene(rng, shapes)
    objs = perceive(img)
    assert len(objs) == len(shapes)
    for kind, xy, *_ in shapes:
        o, d = _match(objs, xy)
        assert d < CENTROID_TOL_PX
        assert classify(o["shape"]) == kind, (kind, o["shape"])


# ------------------------------------------------ matplotlib "paper shapes on a wooden table"


def _photo_like(rng: np.random.Generator):
    import cv2
    from matplotlib import patches
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 4.8), dpi=100)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes([0, 0, 1, 1])
    ax.set_xlim(0, W)
    ax.set_ylim(H, 0)
    ax.axis("off")
    # wood: stripes of varying brown with noise
    yy, xx = np.mgrid[0:H, 0:W]
    grain = 0.5 + 0.5 * np.sin(xx / 9.0 + 4 * np.sin(yy / 60.0)) + 0.2 * rng.standard_normal((H, W))
    wood = np.stack([0.62 + 0.06 * grain, 0.45 + 0.05 * grain, 0.30 + 0.04 * grain], axis=-1)
    ax.imshow(np.clip(wood, 0, 1), extent=(0, W, H, 0), interpolation="bilinear")
    paper = [
        (patches.Circle((130, 120), 45, facecolor=(0.9, 0.15, 0.15)), "circle", (130, 120), np.pi * 45**2),
        (patches.Rectangle((270, 80), 80, 80, angle=20, facecolor=(0.15, 0.3, 0.85)), "square", None, 6400.0),
        (patches.RegularPolygon((500, 130), 3, radius=55, orientation=0.3, facecolor=(0.95, 0.9, 0.2)), "triangle",
         (500, 130), 3 * np.sqrt(3) / 4 * 55**2),
        (patches.Ellipse((200, 340), 150, 70, angle=-25, facecolor=(0.2, 0.65, 0.3)), "ellipse", (200, 340),
         np.pi * 75 * 35),
        (patches.Rectangle((380, 300), 160, 70, angle=-10, facecolor=(0.95, 0.95, 0.95)), "rectangle", None, 11200.0),
    ]  # fmt: skip
    for p, *_ in paper:
        p.set_edgecolor("none")
        ax.add_patch(p)
    canvas.draw()
    img = np.asarray(canvas.buffer_rgba())[..., :3].astype(float) / 255
    # lighting: a lamp at the top left, vignetting; a slight blur; sensor noise; JPEG
    light = 1.15 - 0.45 * np.hypot(xx / W, yy / H) / np.sqrt(2)
    img = cv2.GaussianBlur(img * light[..., None], (0, 0), 0.8) + rng.normal(0, 0.01, img.shape)
    img8 = np.clip(img * 255, 0, 255).astype(np.uint8)
    ok, buf = cv2.imencode(".jpg", img8[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, 85])
    assert ok
    photo = cv2.imdecode(buf, cv2.IMREAD_COLOR)[..., ::-1]
    centres = []
    for p, kind, c, area in paper:
        if c is None:  # a rotated rectangle: its centre from the patch's corners
            verts = p.get_patch_transform().transform([(0, 0), (1, 0), (1, 1), (0, 1)])
            c = verts.mean(axis=0)
        centres.append((kind, np.asarray(c, float), area))
    return photo, centres


def test_photo_like_paper_shapes_on_wood(rng):
    photo, truth = _photo_like(rng)
    objs = perceive(photo)
    assert len(objs) == len(truth), [o.centroid for o in objs]
    for kind, c, area in truth:
        o, d = _match(objs, c)
        assert d < 2 * CENTROID_TOL_PX, (kind, d)
        assert_allclose(o["size"][0], area / (W * H), rtol=AREA_RTOL, err_msg=kind)
        assert classify(o["shape"]) == kind, (kind, o["shape"])


def test_empty_table_has_no_objects(rng):
    img, _ = _raster_scene(rng, [])
    assert perceive(img) == ()


def test_png_roundtrip_through_cv2(tmp_path, rng):
    """perceive works on a file written by another library path (cv2 directly)."""
    import cv2

    from mirrorsim.sim.shapes_render import read_png

    img, _ = _raster_scene(rng, SHAPES[:2])
    cv2.imwrite(str(tmp_path / "x.png"), img[..., ::-1])
    back = read_png(tmp_path / "x.png")
    assert back is not None and back.shape == img.shape
    assert len(perceive(back)) == 2
    assert read_png(tmp_path / "missing.png") is None


# ---------------------------------------------------------------------- superellipse fit


def _angle_diff(a: float, b: float, period: float) -> float:
    d = (a - b) % period
    return min(d, period - d)


@pytest.mark.parametrize("seed", range(8))
def test_fit_recovers_known_superellipse(seed):
    rng = np.random.default_rng(100 + seed)
    ax_, ay_ = rng.uniform(20, 60), rng.uniform(20, 60)
    if abs(ax_ - ay_) < 8:
        ay_ = ax_ * 0.6
    true = Superellipse(
        rng.uniform(100, 300, 2),
        float(rng.uniform(-np.pi, np.pi)),
        ax_,
        ay_,
        float(rng.uniform(0.2, 1.0)),
        0.0,
        0.0,
    )
    pts = superellipse_points(true, 400) + rng.normal(0, 0.2, (400, 2))
    fit = fit_superellipse(pts)
    assert_allclose(fit.center, true.center, atol=0.5)
    # the curve is symmetric under a half turn; swapping the axes is a quarter turn
    if abs(fit.ax - true.ax) < abs(fit.ax - true.ay):
        assert_allclose([fit.ax, fit.ay], [true.ax, true.ay], rtol=FIT_AXES_RTOL)
        assert _angle_diff(fit.angle, true.angle, np.pi) < FIT_ANGLE_TOL
    else:
        assert_allclose([fit.ax, fit.ay], [true.ay, true.ax], rtol=FIT_AXES_RTOL)
        assert _angle_diff(fit.angle, true.angle + np.pi / 2, np.pi) < FIT_ANGLE_TOL
    assert abs(fit.eps - true.eps) < FIT_EPS_ATOL
    assert abs(fit.t) < 0.05 and abs(fit.b) < 0.05
    assert fit.rms < 0.02


def test_fit_finds_tapering_of_a_triangle():
    t = np.pi / 2 + np.array([0, 2 * np.pi / 3, 4 * np.pi / 3])
    verts = 40 * np.c_[np.cos(t), np.sin(t)] + 150
    seg = np.roll(verts, -1, axis=0) - verts
    pts = np.concatenate(
        [verts[k] + seg[k] * np.linspace(0, 1, 60, endpoint=False)[:, None] for k in range(3)]
    )
    fit = fit_superellipse(pts)
    aspect, eps, taper, bend = fit.shape_vector()
    assert taper > 0.6 and eps < 0.3 and bend < 0.1
    assert_allclose(aspect, np.sqrt(3) / 2, atol=0.08)


def test_compiled_lm_matches_scipy_least_squares(rng):
    """The compiled Levenberg-Marquardt reaches (at least) scipy's optimum on the same cost."""
    from scipy.optimize import least_squares

    for k in range(4):
        true = Superellipse(np.array([200.0, 150.0]), 0.3 * k, 45.0, 25.0, 0.3 + 0.2 * k, 0.0, 0.0)
        pts = superellipse_points(true, 64) + rng.normal(0, 0.3, (64, 2))
        ours = fit_superellipse(pts, n_points=64)
        q_ours = np.array([*ours.center, ours.angle, ours.ax, ours.ay, ours.eps, ours.t, ours.b])
        lo = [-np.inf, -np.inf, -np.inf, 0.5, 0.5, 0.1, -1.0, -1.0]
        hi = [np.inf, np.inf, np.inf, 1e4, 1e4, 1.2, 1.0, 1.0]
        ref = least_squares(
            superellipse_residuals, np.clip(q_ours + 0.01, lo, hi), bounds=(lo, hi), args=(pts, 0.3)
        )
        ours_cost = 0.5 * np.sum(superellipse_residuals(q_ours, pts, 0.3) ** 2)
        assert ours_cost <= ref.cost * 1.01 + 1e-6


def test_shape_vector_is_scale_and_rotation_free():
    base = Superellipse(np.array([100.0, 100.0]), 0.0, 40.0, 20.0, 0.4, 0.0, 0.0)
    ref = fit_superellipse(superellipse_points(base, 300)).shape_vector()
    for scale, ang in [(0.6, 0.7), (1.8, -2.0), (1.0, np.pi / 2)]:
        s = base._replace(ax=40 * scale, ay=20 * scale, angle=ang)
        assert_allclose(
            fit_superellipse(superellipse_points(s, 300)).shape_vector(), ref, atol=0.03
        )


def test_fit_rejects_too_few_points():
    with pytest.raises(ValueError, match="at least 8"):
        fit_superellipse(np.zeros((3, 2)))


def test_spatial_features_axes():
    def obj(x, y):
        return ObjectFeatures(
            [x, y], [x, y, x, y], {"colour": [0, 0, 0], "shape": [1, 1, 0, 0], "size": [0.01]}
        )

    left, right, up = obj(10, 50), obj(90, 50), obj(50, 0)
    assert_allclose(spatial_features(left, right), [-1, 0])  # "left of": v_x < 0
    assert_allclose(spatial_features(up, obj(50, 80)), [0, -1])  # "above": v_y < 0 (y down)
    assert_allclose(spatial_features(left, left), [0, 0])
    assert_allclose(np.linalg.norm(spatial_features(up, right)), 1.0)


def test_analytic_jacobian_matches_central_differences(rng):
    from mirrorsim.language.perception import _jacobian_nb, _residuals_nb

    for _ in range(20):
        q = np.array(
            [
                100.0,
                100.0,
                rng.uniform(-3, 3),
                rng.uniform(20, 50),
                rng.uniform(15, 40),
                rng.uniform(0.15, 1.2),
                rng.uniform(-0.9, 0.9),
                rng.uniform(-0.5, 0.5),
            ]
        )
        pts = rng.uniform(40, 160, (30, 2))
        jac = _jacobian_nb(q, pts, 0.3)
        num = np.zeros_like(jac)
        for j in range(8):
            h = 1e-6 * max(1.0, abs(q[j]))
            qp, qm = q.copy(), q.copy()
            qp[j] += h
            qm[j] -= h
            num[:, j] = (_residuals_nb(qp, pts, 0.3) - _residuals_nb(qm, pts, 0.3)) / (2 * h)
        assert_allclose(jac, num, rtol=1e-6, atol=1e-6 * np.abs(num).max())


def test_strong_lighting_and_texture_give_no_spurious_objects():
    """Twice the renderer's usual spread of gain, gradient, vignetting, texture and shadow."""
    from mirrorsim.language.scene import SceneSpec, random_scene, render_scene

    rng = np.random.default_rng(5)
    found = total = spurious = 0
    for _ in range(12):
        sc = random_scene(rng, SceneSpec(n_objects=(4, 7)))
        objs = perceive(render_scene(sc, rng, variation=2.0))
        total += len(sc.objects)
        spurious += max(len(objs) - len(sc.objects), 0)
        found += sum(
            min(np.hypot(*(o.centroid - s.center)) for o in objs) < 0.5 * s.radius
            for s in sc.objects
        )
    assert found == total and spurious == 0


def test_grey_but_bright_objects_are_kept(rng):
    """The grey-region filter drops texture, not a white card on a grey table (ratio ~2)."""
    img = np.full((H, W, 3), 0.45)
    yy, xx = np.mgrid[0:H, 0:W]
    card = _inside("square", xx + 0.5, yy + 0.5, 320.0, 240.0, 40.0, 0.3)
    img[card] = 0.95
    img = np.clip((img + rng.normal(0, 0.01, img.shape)) * 255, 0, 255).astype(np.uint8)
    objs = perceive(img)
    assert len(objs) == 1 and classify(objs[0]["shape"]) == "square"
    # 0.95 / 0.45 * 0.6 = 1.27, soft-clipped: 0.75 + 0.25 (1 - exp(-0.52 / 0.25)) = 0.97
    assert_allclose(objs[0]["colour"], soft_clip(np.full(3, 0.95 / 0.45 * 0.6)), atol=0.01)
    assert np.all(objs[0]["colour"] < 1.0)


def test_soft_clip_keeps_light_table_colours_and_the_order_of_bright_ones():
    x = np.linspace(0.0, 0.75, 16)
    assert_allclose(soft_clip(x), x)  # the light-table range is unchanged
    hi = np.array([0.8, 1.0, 1.5, 2.5, 4.0])
    y = soft_clip(hi)
    assert np.all(np.diff(y) > 0) and np.all(y < 1.0) and np.all(y > 0.75)
    assert soft_clip(np.array([-0.2]))[0] == 0.0
    # continuous at the knee
    assert abs(soft_clip(np.array([0.75 + 1e-9]))[0] - 0.75) < 1e-8


def test_grey_and_rgba_images_are_accepted(rng):
    img, _ = _raster_scene(rng, SHAPES[:3])
    rgba = np.concatenate([img, np.full(img.shape[:2] + (1,), 255, np.uint8)], axis=2)
    a, b = perceive(img), perceive(rgba)
    assert len(a) == len(b) == 3
    assert_allclose([o.centroid for o in a], [o.centroid for o in b])
    # a grey camera: only brightness tells objects from the table (a mild darkening reads as
    # shadow), so a black disc and a white square on a mid-grey table
    yy, xx = np.mgrid[0:H, 0:W]
    grey = np.full((H, W), 0.5)
    grey[_inside("circle", xx + 0.5, yy + 0.5, 200.0, 240.0, 40.0, 0.0)] = 0.05
    grey[_inside("square", xx + 0.5, yy + 0.5, 450.0, 240.0, 40.0, 0.2)] = 0.95
    grey = np.clip((grey + rng.normal(0, 0.01, grey.shape)) * 255, 0, 255).astype(np.uint8)
    found = perceive(grey)
    assert sorted(classify(o["shape"]) for o in found) == ["circle", "square"]
    with pytest.raises(ValueError, match="expected an image of shape"):
        perceive(np.zeros((10, 10, 2), np.uint8))


def test_objects_on_a_gingham_cloth_are_found(rng):
    """A two-colour check finer than any smooth table model: against the mean colour every
    white cell stands out (no object found with one table colour); with the table's colours
    clustered, the objects are found and the cloth is no object."""
    from mirrorsim.language.perception import PerceptionParams

    yy, xx = np.mgrid[0:H, 0:W]
    check = ((xx // 16) + (yy // 16)) % 2 == 0
    img = np.where(check[..., None], [0.95, 0.95, 0.95], [0.55, 0.65, 0.85])
    shapes = [
        ("square", 160.0, 140.0, [0.85, 0.35, 0.1]),
        ("circle", 460.0, 320.0, [0.1, 0.5, 0.2]),
    ]
    for kind, cx, cy, colour in shapes:
        img[_inside(kind, xx + 0.5, yy + 0.5, cx, cy, 40.0, 0.3)] = colour
    img = np.clip((img + rng.normal(0, 0.01, img.shape)) * 255, 0, 255).astype(np.uint8)
    plain = perceive(img, PerceptionParams(table_colours=1))
    objs = perceive(img)
    assert len(objs) == len(shapes), (len(plain), len(objs))
    for _kind, cx, cy, _ in shapes:
        assert min(np.hypot(o.centroid[0] - cx, o.centroid[1] - cy) for o in objs) < 3.0
    assert len(plain) != len(shapes)  # the smooth model alone does not find them


def test_a_plain_table_has_one_colour(rng):
    from mirrorsim.language.perception import PerceptionParams, _fit_table, table_colours

    img = np.clip((np.full((H, W, 3), 0.6) + rng.normal(0, 0.02, (H, W, 3))) * 255, 0, 255)
    img = img.astype(np.uint8)
    cols = table_colours(img, _fit_table(img, PerceptionParams()))
    assert_allclose(cols, np.ones((1, 3)))
