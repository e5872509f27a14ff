r"""Model-free partial pose from the homography between the desired and the current images of a planar
target (Malis, Chaumette & Boudet 1999; Malis & Vargas 2007): the rotation :math:`{}^cR_{c^*}`, the
translation up to the plane distance :math:`{}^ct_{c^*}/d^*`, the plane normal :math:`n^*` and the
depth ratios :math:`Z/Z^*`, from matched points alone (no 3D model of the target).

**The homography.** The target's points lie on a plane :math:`n^{*T} X^* = d^*` of the desired camera
frame c* (unit normal :math:`n^*` pointing from the camera to the plane, distance :math:`d^* > 0` [m]).
A point moves to the current camera as :math:`X = {}^cR_{c^*} X^* + {}^ct_{c^*}` and, on the plane,
:math:`1 = n^{*T} X^* / d^*`, so

.. math::
    X = H X^*, \qquad H = {}^cR_{c^*} + \frac{{}^ct_{c^*}\, n^{*T}}{d^*}, \qquad
    Z\, m = Z^*\, H\, m^*

with :math:`m = (x, y, 1)` and :math:`m^* = (x^*, y^*, 1)` the normalized image points [-] of the same
plane point in the current and desired images and Z, Z* its depths [m]. The points give H up to scale;
the Euclidean H above has its middle singular value equal to 1 (Malis & Vargas 2007), which fixes
the scale, and the sign is the one that puts the points in front of both cameras (Z, Z* > 0).

**Depth ratio.** The third row of :math:`Z m = Z^* H m^*` gives, for every point,

.. math::
    \frac{Z}{Z^*} = e_3^T H\, m^*
                = \det(H)\, \frac{n^{*T} m^*}{n^T m}, \qquad
    \det(H) = 1 + \frac{n^{*T}\, {}^{c^*}R_c\, {}^ct_{c^*}}{d^*} = \frac{d}{d^*}

(:math:`n = {}^cR_{c^*} n^*` the normal in the current frame, :math:`d = d^* + n^T\,{}^ct_{c^*}` the
current distance to the plane; the second form follows from :math:`Z = d / n^T m`,
:math:`Z^* = d^* / n^{*T} m^*` and :math:`\det(R + t n^{*T}/d^*) = 1 + n^{*T} R^T t / d^*`). qpservo uses
the first form, :math:`e_3^T H m^*`: it needs no decomposition, so it stays defined when the translation
vanishes and the normal with it (at the goal).

**Translation.** Only :math:`{}^ct_{c^*}/d^*` [-] is known: a scene twice as large and twice as far
gives the same images. The 2-1/2D features need no translation, only the depth ratio and, in their
interaction matrix, one metric scalar: the desired depth :math:`Z^*` [m] of the reference point.

**Estimation.** H is the normalized direct linear transform (Hartley 1997) of the N >= 4 matches, in
double precision: the points of each image are centred and scaled to a mean distance of sqrt(2), the
2N x 9 system :math:`A h = 0` is solved by SVD (least squares for N > 4), and the conditioning is
undone. OpenCV's ``findHomography`` converts the points to 32-bit floats, which limits it to a relative
error of about 1e-7; the decomposition is OpenCV's ``decomposeHomographyMat`` (Malis & Vargas 2007) in
double precision. The matches determine H when the design matrix has rank 8: its 8th singular value,
relative to the largest, is the test (``min_conditioning``); collinear points, or three of four
on a line, give a rank below 8 and are refused (:class:`~qpservo.errors.InvalidValueError`), and so is a
singular H (its smallest singular value below ``min_conditioning`` times its largest: the points of one
image only are collinear).

**Choosing the solution.** The decomposition gives four solutions, two pairs
:math:`(R_a, \pm t_a, \pm n_a)`, :math:`(R_b, \pm t_b, \pm n_b)` (Malis & Vargas 2007):

1. *Visibility*: every point is in front of both cameras, :math:`n^{*T} m^*_i > 0` in the desired image
   and :math:`(R n^*)^T m_i > 0` in the current one (the plane's depth :math:`Z = d/n^T m`, with d and d*
   > 0). This keeps at most one solution of each pair, and sometimes one in all (the current image
   settles it).
2. *Reference normal*: of the (usually two) left, the one whose normal :math:`n^*` is closest to a
   reference normal, the largest :math:`n_{ref}^T n^*`. :math:`n^*` is the target plane's normal in the
   desired camera, which does not change while the camera moves (static target): the reference is a
   rough prior at the first image (``(0, 0, 1)``: the target roughly faces the desired camera) and the
   previous image's choice afterwards (:class:`~qpservo.sim.tasks_homography.HomographyTwoHalfDTask`).
   When the two normals are close the two rotations are too (less than half the normals' angle apart):
   with the prior (0, 0, 1) and a target tilted 13 to 30 deg, a few percent of random views pick the
   other solution; within 10 deg of the prior, 7 of 4479 random views did (camera rotations of
   0.4 rad and offsets of 0.1 m rms; their rotations 0.4-3.6 deg off), none of the test's
   (tests/test_homography.py).

**Noise.** Four points determine H exactly, so nothing averages their noise out, and the rotation
absorbs the error of the normal, which comes from the perspective distortion of a small target alone:
for a 0.12 m square 0.45 m away (90-300 px wide), Gaussian noise in both images gives a median rotation
error of 0.19 deg at 0.05 px, 2.4 deg at 0.5 px and 10 deg at 2 px (about linear), twice that of
solvePnP on the same points, which knows the square's size.

**Nearly a pure rotation.** When :math:`\|H^T H - I\|_\infty < 10^{-3}` (about
:math:`\|t\|/d^* < 5\cdot 10^{-4}`, near the goal) OpenCV returns the one solution :math:`R = H`, t = 0,
n = 0, which is within :math:`\|t\|/2d^*` rad of the rotation. H no longer tells the normal, so
qpservo takes the reference normal as :math:`n^*` (the previous image's, while servoing) and the
rotation that agrees with H on the plane orthogonal to it: with a, b, :math:`n^*` a right-handed
orthonormal basis, :math:`R\,[a, b, n^*] = [Ha, Hb, Ha \times Hb]` (made orthonormal by SVD) and
:math:`t/d^* = (H - R)\, n^*`. With the true normal this is the exact decomposition
:math:`H = R + t n^{*T}`; with a normal off by an angle phi, R is off by about :math:`\|t\|/d^*\,\sin\phi`
rad at most. The result reports ``rotation_only``. Otherwise OpenCV's rotations are kept: H scaled to
a middle singular value of 1 always has an exact decomposition, and they are orthonormal to round-off.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .._validation import as_finite, positive_number
from ..errors import InvalidShapeError, InvalidValueError

#: default smallest relative singular value (8th / 1st) of the conditioned DLT system: about 0.3 for a
#: square seen at a moderate angle, 0.03 at 85 deg of tilt, 4e-4 for three of four points within 0.5 px
#: of a line in a 160 px wide image, 1e-17 for exactly collinear points
MIN_CONDITIONING = 1e-3


def _conditioning(xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Hartley's conditioning: the points (N, 2) centred and scaled to a mean distance of sqrt(2), and
    the (3, 3) similarity T that does it (``T @ (x, y, 1)``)."""
    centre = xy.mean(axis=0)
    spread = np.linalg.norm(xy - centre, axis=1).mean()
    if spread <= 0.0:
        raise InvalidValueError(f"the points must not all coincide, got {xy.tolist()}")
    s = np.sqrt(2.0) / spread
    T = np.array([[s, 0.0, -s * centre[0]], [0.0, s, -s * centre[1]], [0.0, 0.0, 1.0]])
    return (xy - centre) * s, T


def _matches(xy, xy_desired) -> tuple[np.ndarray, np.ndarray]:
    xy = as_finite("xy (current normalized points)", xy, shape=(None, 2))
    xy_desired = as_finite("xy_desired (desired normalized points)", xy_desired, shape=(None, 2))
    if xy.shape != xy_desired.shape:
        raise InvalidShapeError(
            f"xy and xy_desired must match point for point, got shapes {xy.shape} and {xy_desired.shape}")
    if xy.shape[0] < 4:
        raise InvalidShapeError(f"a homography needs at least 4 matched points, got {xy.shape[0]}")
    return xy, xy_desired


def estimate_homography(xy, xy_desired, min_conditioning: float = MIN_CONDITIONING) -> np.ndarray:
    r"""Euclidean homography H (3, 3) with :math:`m \propto H m^*` from matched normalized points.

    Args:
        xy: current normalized image points (N, 2) [-], N >= 4, on one plane of the scene.
        xy_desired: the same points in the desired image (N, 2) [-].
        min_conditioning: smallest accepted ratio of the DLT system's 8th to 1st singular value.

    Returns:
        H scaled to a middle singular value of 1, with the sign giving :math:`e_3^T H m^*_i > 0` (the
        depth ratios :math:`Z_i / Z^*_i`) for every point.

    Raises:
        InvalidShapeError: fewer than 4 points, or shapes that differ; NonFiniteError: NaN or inf;
        InvalidValueError: the points do not determine a homography (collinear, three of four on a
        line, coincident), or no sign puts them all in front of both cameras.
    """
    xy, xy_desired = _matches(xy, xy_desired)
    return _estimate(xy, xy_desired, positive_number("min_conditioning [-]", min_conditioning))


def _estimate(xy: np.ndarray, xy_desired: np.ndarray, min_conditioning: float) -> np.ndarray:
    """:func:`estimate_homography` of checked points."""
    a, Ta = _conditioning(xy_desired)
    b, Tb = _conditioning(xy)
    n = a.shape[0]
    ah = np.column_stack([a, np.ones(n)])
    A = np.zeros((2 * n, 9))
    A[0::2, 0:3] = ah
    A[0::2, 6:9] = -b[:, :1] * ah
    A[1::2, 3:6] = ah
    A[1::2, 6:9] = -b[:, 1:] * ah
    _, sv, Vt = np.linalg.svd(A)
    ratio = sv[7] / sv[0]
    if not ratio > min_conditioning:
        raise InvalidValueError(
            f"the {n} points do not determine a homography (collinear, or three of four on a line): "
            f"relative singular value {ratio:.2e} of the DLT system <= {min_conditioning:g}")
    H = np.linalg.solve(Tb, Vt[-1].reshape(3, 3) @ Ta)
    sv = np.linalg.svd(H, compute_uv=False)
    if not sv[2] > min_conditioning * sv[0]:
        raise InvalidValueError(
            f"the homography is singular (relative singular value {sv[2] / sv[0]:.2e} <= "
            f"{min_conditioning:g}): the points of one image are collinear, or three of four on a line")
    H /= sv[1]
    ratios = np.column_stack([xy_desired, np.ones(n)]) @ H[2]
    if np.all(ratios < 0.0):
        H, ratios = -H, -ratios
    if not np.all(ratios > 0.0):
        raise InvalidValueError(
            f"no rigid motion of a plane maps the desired points to the current ones with every point "
            f"in front of both cameras (depth ratios {ratios.tolist()})")
    return H


def _nearest_rotation(M: np.ndarray) -> np.ndarray:
    U, _, Vt = np.linalg.svd(M)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt


def _rotation_about_plane(H: np.ndarray, normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(R, t/d*)`` with ``H = R + t n^T`` for the unit normal ``n`` (see "Nearly a pure rotation")."""
    n = normal / np.linalg.norm(normal)
    a = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    basis = np.column_stack([a, np.cross(n, a), n])  # right-handed: a x b = n
    Ha, Hb = H @ basis[:, 0], H @ basis[:, 1]
    R = _nearest_rotation(np.column_stack([Ha, Hb, np.cross(Ha, Hb)])) @ basis.T
    return R, (H - R) @ n


def decompose_homography(H, reference_normal=None) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    r"""All solutions ``(cRcd (3, 3), ctcd / d* (3,), n* (3,))`` of :math:`H = R + t n^{*T}` (OpenCV's
    ``decomposeHomographyMat``, Malis & Vargas 2007, or, where its round-off gives NaN, the SVD
    method :func:`_decompose_svd`): four, or one for a nearly pure rotation, which
    is completed with ``reference_normal`` (3,) when given (the nearest rotation to H, t = n = 0,
    otherwise; see the module docstring)."""
    H = as_finite("H", H, shape=(3, 3))
    if reference_normal is not None:
        reference_normal = as_finite("reference_normal", reference_normal, shape=(3,))
        if not np.linalg.norm(reference_normal) > 0.0:
            raise InvalidValueError(f"reference_normal must be a non-zero (3,) vector, got {reference_normal}")
    return _decompose(H, reference_normal)


def _decompose(H: np.ndarray, reference_normal: np.ndarray | None) -> list:
    """:func:`decompose_homography` of a checked H."""
    _, Rs, ts, ns = cv2.decomposeHomographyMat(H, np.eye(3))
    if len(Rs) > 1:
        solutions = [(R, t.ravel(), n.ravel()) for R, t, n in zip(Rs, ts, ns)]
        if all(np.isfinite(R).all() and np.isfinite(t).all() and np.isfinite(n).all() for R, t, n in solutions):
            return solutions  # orthonormal to round-off: the decomposition is exact
        # OpenCV takes square roots of quantities that are >= 0 exactly but can be -1e-18 after
        # round-off (a normal along the optical axis with the translation in a coordinate plane, as
        # the homography scenario's facing desired pose gives): all its solutions are NaN then
        return _decompose_svd(H)
    if reference_normal is None:
        return [(_nearest_rotation(H), np.zeros(3), np.zeros(3))]
    n = reference_normal / np.linalg.norm(reference_normal)
    R, t = _rotation_about_plane(H, n)
    return [(R, t, n)]


def _decompose_svd(H: np.ndarray) -> list:
    r"""The four solutions ``(R, t, n)`` of :math:`H = R + t n^T` by the SVD of :math:`H^T H` (Ma,
    Soatto, Kosecka & Sastry, *An Invitation to 3-D Vision*, 2004, Algorithm 5.2): with H scaled to a
    middle singular value 1, :math:`H^T H = V \operatorname{diag}(\sigma_1^2, 1, \sigma_3^2) V^T`,
    :math:`u_\pm = (\sqrt{1 - \sigma_3^2}\, v_1 \pm \sqrt{\sigma_1^2 - 1}\, v_3) /
    \sqrt{\sigma_1^2 - \sigma_3^2}`, :math:`R = [H v_2, H u, H v_2 \times H u]\,[v_2, u, v_2 \times
    u]^T`, :math:`n = v_2 \times u`, :math:`t = (H - R) n`, and each with :math:`(t, n) \to (-t, -n)`.
    The square roots' arguments are clamped at 0 (they are >= 0 exactly)."""
    H = H / np.linalg.svd(H, compute_uv=False)[1]
    eigenvalues, V = np.linalg.eigh(H.T @ H)  # ascending: sigma_3^2, 1, sigma_1^2
    s3, _, s1 = eigenvalues
    V = V[:, ::-1]
    if np.linalg.det(V) < 0.0:
        V = -V
    v1, v2, v3 = V.T
    a, b = np.sqrt(max(1.0 - s3, 0.0)), np.sqrt(max(s1 - 1.0, 0.0))
    scale = np.sqrt(max(s1 - s3, 1e-300))
    solutions = []
    for u in ((a * v1 + b * v3) / scale, (a * v1 - b * v3) / scale):
        Hv2, Hu = H @ v2, H @ u
        R = np.column_stack([Hv2, Hu, np.cross(Hv2, Hu)]) @ np.column_stack([v2, u, np.cross(v2, u)]).T
        n = np.cross(v2, u)
        t = (H - R) @ n
        solutions += [(R, t, n), (R, -t, -n)]
    return solutions


@dataclass(frozen=True)
class PartialPose:
    r"""The partial pose of the current camera relative to the desired one, from a homography.

    Attributes:
        H: Euclidean homography (3, 3), :math:`m \propto H m^*` (middle singular value 1).
        cRcd: rotation (3, 3) of the desired camera in the current one, :math:`{}^cR_{c^*}`.
        t_over_d: :math:`{}^ct_{c^*}/d^*` (3,) [-] (the translation up to the plane distance d*).
        normal: :math:`n^*` (3,), unit normal of the target plane in the desired camera (towards the
            plane); the reference normal when ``rotation_only``.
        depth_ratio: :math:`Z_i / Z^*_i = e_3^T H m^*_i` (N,) [-] of the matched points.
        solutions: every solution of the decomposition, ``(R, t/d*, n*)`` tuples.
        visible: indices into ``solutions`` of those that pass the visibility test.
        chosen: index into ``solutions`` of the one returned.
        rotation_only: H is a rotation to OpenCV's 1e-3: the normal is the reference one, not measured.
    """

    H: np.ndarray
    cRcd: np.ndarray
    t_over_d: np.ndarray
    normal: np.ndarray
    depth_ratio: np.ndarray
    solutions: tuple
    visible: tuple
    chosen: int
    rotation_only: bool

    @property
    def cdRc(self) -> np.ndarray:
        r""":math:`{}^{c^*}R_c = {}^cR_{c^*}^T` (3, 3), the rotation of the 2-1/2D feature's theta-u."""
        return self.cRcd.T

    def transfer(self, xy_desired) -> tuple[np.ndarray, np.ndarray]:
        r"""Current image (M, 2) [-] and depth ratio :math:`Z/Z^*` (M,) [-] of the plane points whose
        desired images are ``xy_desired`` (M, 2) (or one (2,) point): :math:`H m^*` and its third
        component."""
        pts = as_finite("xy_desired", xy_desired)
        one = pts.shape == (2,)
        pts = as_finite("xy_desired", np.atleast_2d(pts), shape=(None, 2))
        mapped = np.column_stack([pts, np.ones(len(pts))]) @ self.H.T
        ratio = mapped[:, 2]
        if not np.all(ratio > 0.0):
            raise InvalidValueError(f"a transferred point is behind a camera (depth ratio {ratio.tolist()})")
        xy = mapped[:, :2] / ratio[:, None]
        return (xy[0], ratio[0]) if one else (xy, ratio)


def visible_solutions(solutions, xy, xy_desired) -> list[int]:
    r"""Indices of the solutions ``(R, t/d*, n*)`` that put every point in front of both cameras:
    :math:`n^{*T} m^*_i > 0` and :math:`(R n^*)^T m_i > 0` (Malis & Vargas 2007). A pure-rotation
    solution (n = 0) has no plane to test and is kept."""
    xy, xy_desired = _matches(xy, xy_desired)
    return _visible(solutions, xy, xy_desired)


def _visible(solutions, xy: np.ndarray, xy_desired: np.ndarray) -> list[int]:
    R = np.array([s[0] for s in solutions])  # (K, 3, 3)
    n = np.array([s[2] for s in solutions])  # (K, 3)
    front_desired = xy_desired @ n[:, :2].T + n[:, 2] > 0.0  # (N, K): n*^T m*_i > 0
    n_current = np.einsum("kij,kj->ki", R, n)
    front_current = xy @ n_current[:, :2].T + n_current[:, 2] > 0.0  # (R n*)^T m_i > 0
    keep = ~n.any(axis=1) | (front_desired.all(axis=0) & front_current.all(axis=0))
    return np.flatnonzero(keep).tolist()


def partial_pose(xy, xy_desired, reference_normal=(0.0, 0.0, 1.0),
                 min_conditioning: float = MIN_CONDITIONING) -> PartialPose:
    r"""The homography of the matches, its decomposition and the physically valid solution.

    Args:
        xy: current normalized image points (N, 2) [-], N >= 4, of a planar target.
        xy_desired: the same points in the desired image (N, 2) [-].
        reference_normal: (3,) the expected target normal in the desired camera (towards the plane):
            a prior at the first image, the previous choice afterwards; the visible solution with the
            closest normal is chosen (see the module docstring).
        min_conditioning: see :func:`estimate_homography`.

    Raises:
        InvalidShapeError, NonFiniteError, InvalidValueError: as :func:`estimate_homography`; also
        InvalidValueError when no solution passes the visibility test or the reference normal is zero.
    """
    ref = as_finite("reference_normal", reference_normal, shape=(3,))
    if not np.linalg.norm(ref) > 0.0:
        raise InvalidValueError(f"reference_normal must be a non-zero (3,) vector, got {ref.tolist()}")
    xy, xy_desired = _matches(xy, xy_desired)
    H = _estimate(xy, xy_desired, positive_number("min_conditioning [-]", min_conditioning))
    ref = ref / np.linalg.norm(ref)
    solutions = _decompose(H, ref)
    rotation_only = len(solutions) == 1
    visible = [0] if rotation_only else _visible(solutions, xy, xy_desired)
    if not visible:
        raise InvalidValueError(
            "no solution of the homography decomposition puts every point in front of both cameras")
    chosen = max(visible, key=lambda k: float(ref @ solutions[k][2]))
    R, t, n = solutions[chosen]
    ratio = np.column_stack([xy_desired, np.ones(len(xy))]) @ H[2]
    return PartialPose(H=H, cRcd=R, t_over_d=t, normal=n, depth_ratio=ratio, solutions=tuple(solutions),
                       visible=tuple(visible), chosen=chosen, rotation_only=rotation_only)
