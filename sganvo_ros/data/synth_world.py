"""A procedural street, ray-cast with numpy: the synthetic drives' world.

The world is built once along a road centreline: a ground ribbon of triangles (road with lane
markings, kerbs, pavement, verges), buildings, parked cars, poles and trees as boxes, never
on the road, and a sky at infinity. Every surface carries its texture in its own coordinates
(world x/z for the ground, metres along each face for the rest) and is lit by a fixed sun, so
every camera sees the same radiance at a point: views agree up to occlusion, which is what
photometric warping needs. Textures fade their finer octaves where a pixel covers more than
a few of their periods, so distant surfaces do not alias.

Rendering is per view: cull faces by distance, by facing and by their clipped screen box,
then intersect each face only with the rays inside its box (Moller-Trumbore reduced to one
3x3 product per face, as the ray origin is shared) and keep the nearest hit per pixel.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

GROUND, BUILDING, CAR_BODY, CAR_GLASS, POLE, TRUNK, FOLIAGE = range(7)

MAX_RANGE_M = 120.0
NEAR_M = 0.05
_EPS = 1e-6
_SUN = np.array([-0.35, -0.85, 0.4]) / np.linalg.norm([-0.35, -0.85, 0.4])
_AMBIENT, _DIFFUSE = 0.55, 0.5

ROAD_HALF_WIDTH = 6.0
KERB_WIDTH = 0.15
PAVEMENT_EDGE = 9.5
LANE_LINE = 3.3
LINE_HALF_WIDTH = 0.07
DASH_PERIOD, DASH_LENGTH = 6.0, 3.0


@dataclass
class _Faces:
    """Planar faces: triangles ``v0, v0+e1, v0+e2`` or parallelograms ``v0 + a e1 + b e2``."""

    v0: np.ndarray
    e1: np.ndarray
    e2: np.ndarray
    parallelogram: np.ndarray
    two_sided: np.ndarray
    material: np.ndarray
    colour: np.ndarray
    seed: np.ndarray
    # GROUND: (s, l) road coordinates at v0 and their steps along e1, e2.
    # BUILDING: window spacing along and down the face, y of the roof line.
    extra: np.ndarray
    horizontal: np.ndarray

    def __len__(self) -> int:
        return len(self.v0)


class _FaceList:
    def __init__(self) -> None:
        self.rows: dict[str, list] = {field.name: [] for field in dataclasses.fields(_Faces)}

    def add(
        self,
        v0: np.ndarray,
        e1: np.ndarray,
        e2: np.ndarray,
        material: int,
        colour: np.ndarray,
        seed: int,
        parallelogram: bool = True,
        two_sided: bool = False,
        extra: np.ndarray | None = None,
        horizontal: np.ndarray | None = None,
    ) -> None:
        self.rows["v0"].append(v0)
        self.rows["e1"].append(e1)
        self.rows["e2"].append(e2)
        self.rows["parallelogram"].append(parallelogram)
        self.rows["two_sided"].append(two_sided)
        self.rows["material"].append(material)
        self.rows["colour"].append(colour)
        self.rows["seed"].append(seed)
        self.rows["extra"].append(np.zeros(6) if extra is None else extra)
        self.rows["horizontal"].append(np.zeros(3) if horizontal is None else horizontal)

    def add_box(
        self,
        centre: np.ndarray,
        axes: np.ndarray,
        half: np.ndarray,
        material: int,
        colour: np.ndarray,
        seed: int,
        extra: np.ndarray | None = None,
    ) -> None:
        """Add the six outward faces of a box with right-handed unit ``axes`` (rows)."""
        for i in range(3):
            j, k = (i + 1) % 3, (i + 2) % 3
            for sign in (1.0, -1.0):
                ej, ek = 2 * half[j] * axes[j], 2 * half[k] * axes[k]
                e1, e2 = (ej, ek) if sign > 0 else (ek, ej)
                v0 = centre + sign * half[i] * axes[i] - half[j] * axes[j] - half[k] * axes[k]
                flat = [e for e in (e1, e2) if abs(e[1]) < 1e-9 * max(1.0, np.linalg.norm(e))]
                horizontal = flat[0] / np.linalg.norm(flat[0]) if flat else None
                self.add(v0, e1, e2, material, colour, seed, extra=extra, horizontal=horizontal)

    def build(self) -> _Faces:
        """Return the faces as arrays, dropping degenerate ones (bends squeeze the ground)."""
        arrays = {name: np.asarray(values) for name, values in self.rows.items()}
        area = np.linalg.norm(np.cross(arrays["e1"], arrays["e2"]), axis=1)
        keep = area > 1e-9
        return _Faces(**{name: values[keep] for name, values in arrays.items()})


@dataclass(frozen=True)
class _Street:
    """The centreline resampled every metre with its frame: tangent, side (right), ground."""

    points: np.ndarray
    tangent: np.ndarray
    side: np.ndarray
    ground: np.ndarray
    arclength: np.ndarray
    curvature: np.ndarray


def _street(path: np.ndarray, camera_height: float) -> _Street:
    points = np.asarray(path, dtype=np.float64)
    if len(points) < 2:
        raise ValueError("the road centreline needs at least two points")
    delta = np.gradient(points, axis=0)
    flat = delta * np.array([1.0, 0.0, 1.0])
    kernel = np.ones(7) / 7.0
    flat = np.stack(
        [np.convolve(np.pad(flat[:, k], 3, mode="edge"), kernel, "valid") for k in range(3)], 1
    )
    norm = np.linalg.norm(flat, axis=1, keepdims=True)
    tangent = flat / np.maximum(norm, 1e-9)
    side = np.stack([tangent[:, 2], np.zeros(len(points)), -tangent[:, 0]], axis=1)
    steps = np.linalg.norm(np.diff(points * np.array([1.0, 0.0, 1.0]), axis=0), axis=1)
    arclength = np.concatenate([[0.0], np.cumsum(steps)])
    heading = np.unwrap(np.arctan2(tangent[:, 0], tangent[:, 2]))
    curvature = np.gradient(heading) / np.maximum(np.gradient(arclength), 1e-6)
    ground = points + np.array([0.0, camera_height, 0.0])
    return _Street(points, tangent, side, ground, arclength, curvature)


def _distance_to_path(points: np.ndarray, path: np.ndarray) -> np.ndarray:
    """Horizontal distance of each point to the nearest centreline sample."""
    xz = path[:, [0, 2]]
    out = np.empty(len(points))
    for start in range(0, len(points), 256):
        chunk = points[start : start + 256][:, [0, 2]]
        d = np.linalg.norm(chunk[:, None, :] - xz[None, :, :], axis=2)
        out[start : start + 256] = d.min(axis=1)
    return out


def _footprint(centre: np.ndarray, axes: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Points on the outline of a box's horizontal footprint (corners, edge midpoints, centre)."""
    out = [centre]
    for a in (-1.0, 0.0, 1.0):
        for b in (-1.0, 0.0, 1.0):
            out.append(centre + a * half[0] * axes[0] + b * half[1] * axes[1])
    return np.array(out)


class SynthWorld:
    """A static street scene built from a seed along a road centreline."""

    def __init__(self, faces: _Faces, sky_seed: int) -> None:
        self.faces = faces
        self.sky_seed = sky_seed
        corners = self._corners(np.arange(len(faces)))
        self._centre = corners.mean(axis=1)
        self._radius = np.linalg.norm(corners - self._centre[:, None], axis=2).max(axis=1)
        normal = np.cross(faces.e1, faces.e2)
        self._normal = normal / np.linalg.norm(normal, axis=1, keepdims=True)
        # Dual basis of (e1, e2): a point's face coordinates are dot products with it.
        edges = np.stack([faces.e1, faces.e2], axis=1)
        self._dual = np.linalg.solve(edges @ edges.transpose(0, 2, 1), edges)
        self._lengths = np.stack(
            [np.linalg.norm(faces.e1, axis=1), np.linalg.norm(faces.e2, axis=1)], axis=1
        )
        self._rays: dict[tuple, np.ndarray] = {}

    @classmethod
    def build(cls, path: np.ndarray, seed: int, camera_height: float = 1.65) -> SynthWorld:
        """Place the street along ``path`` (centreline at camera height, ~1 m steps)."""
        rng = np.random.default_rng([seed, 2])
        street = _street(path, camera_height)
        faces = _FaceList()
        _add_ground(faces, street, int(rng.integers(1 << 30)))
        objects: list[tuple[np.ndarray, float, Callable[[_FaceList], None]]] = []
        for side in (-1.0, 1.0):
            _plan_buildings(objects, street, side, rng)
            _plan_cars(objects, street, side, rng)
            _plan_poles_and_trees(objects, street, side, rng)
        for footprint, clearance, add in objects:
            if _distance_to_path(footprint, street.points).min() >= clearance:
                add(faces)
        return cls(faces.build(), sky_seed=int(rng.integers(1 << 30)))

    def _corners(self, index: np.ndarray) -> np.ndarray:
        f = self.faces
        v0, e1, e2 = f.v0[index], f.e1[index], f.e2[index]
        para = f.parallelogram[index][:, None]
        third = np.where(para, v0 + e1 + e2, v0 + e2)
        fourth = v0 + e2
        return np.stack([v0, v0 + e1, third, fourth], axis=1)

    def _camera_rays(self, intrinsics: np.ndarray, width: int, height: int) -> np.ndarray:
        key = (intrinsics.tobytes(), width, height)
        if key not in self._rays:
            u, v = np.meshgrid(
                np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64)
            )
            pixels = np.stack([u, v, np.ones_like(u)], axis=-1)
            self._rays[key] = pixels @ np.linalg.inv(intrinsics).T
        return self._rays[key]

    def render(
        self,
        pose: np.ndarray,
        intrinsics: np.ndarray,
        width: int,
        height: int,
        pixel_samples: int = 1,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Render the view of camera ``pose`` (``T_world_cam``).

        Returns linear radiance ``HxWx3`` float32 in about [0, 1] and the z-depth ``HxW``
        float32 in metres, 0 where the ray sees the sky. ``pixel_samples`` (odd): rays along
        each side of a pixel, averaged as a real pixel integrates the light falling on it.
        One ray through the centre leaves the edges of faces aliased, and as the camera moves
        by a fraction of a pixel they jump, which no real camera does. The depth is always
        that of the centre ray.
        """
        check_pixel_samples(pixel_samples)
        if pixel_samples > 1:
            return self._render_supersampled(pose, intrinsics, width, height, pixel_samples)
        rotation, origin = pose[:3, :3], pose[:3, 3]
        rays = self._camera_rays(intrinsics, width, height) @ rotation.T
        depth = np.full((height, width), np.inf)
        face_id = np.full((height, width), -1, dtype=np.int64)
        for f, (v_lo, v_hi, u_lo, u_hi), nearest, mat, tn, para in self._visible(
            rotation, origin, intrinsics, width, height
        ):
            if depth[v_lo:v_hi, u_lo:u_hi].max() < nearest:
                continue  # hidden behind what is drawn already (faces come near to far)
            sub = rays[v_lo:v_hi, u_lo:u_hi] @ mat
            with np.errstate(divide="ignore", invalid="ignore"):
                inv = 1.0 / sub[..., 0]
                u = sub[..., 1] * inv
                v = sub[..., 2] * inv
                t = tn * inv
                z = depth[v_lo:v_hi, u_lo:u_hi]
                hit = (u >= -_EPS) & (v >= -_EPS) & (t > NEAR_M) & (t < z)
                hit &= ((u <= 1 + _EPS) & (v <= 1 + _EPS)) if para else (u + v <= 1 + _EPS)
            z[hit] = t[hit]
            face_id[v_lo:v_hi, u_lo:u_hi][hit] = f
        image = np.empty((height, width, 3))
        hit = face_id >= 0
        image[~hit] = self._sky(rays[~hit])
        focal = 0.5 * (intrinsics[0, 0] + intrinsics[1, 1])
        image[hit] = self._shade(face_id[hit], depth[hit], rays[hit], origin, focal)
        depth[~hit] = 0.0
        return image.astype(np.float32), depth.astype(np.float32)

    def _render_supersampled(self, pose, intrinsics, width, height, samples):
        """Render ``samples x samples`` rays a pixel and average them (see :meth:`render`)."""
        fine = np.array(intrinsics, dtype=np.float64)
        fine[:2] *= samples
        fine[:2, 2] += (samples - 1) / 2  # pixel centres of the fine grid's blocks stay put
        radiance, depth = self.render(pose, fine, width * samples, height * samples)
        blocks = radiance.reshape(height, samples, width, samples, 3)
        centre = samples // 2
        return blocks.mean(axis=(1, 3)), depth[centre::samples, centre::samples].copy()

    def _visible(self, rotation, origin, intrinsics, width, height):
        """Yield ``(face, screen box, nearest depth, 3x3 matrix, t numerator, parallelogram)``."""
        f = self.faces
        near = np.nonzero(
            np.linalg.norm(self._centre - origin, axis=1) - self._radius < MAX_RANGE_M
        )[0]
        facing = np.einsum("ij,ij->i", self._normal[near], origin - f.v0[near]) > 0
        near = near[facing | f.two_sided[near]]
        if near.size == 0:
            return
        cam = (self._corners(near) - origin) @ rotation
        z = cam[..., 2]
        nxt = np.roll(cam, -1, axis=1)
        zn = nxt[..., 2]
        crossing = (z - NEAR_M) * (zn - NEAR_M) < 0
        with np.errstate(divide="ignore", invalid="ignore"):
            alpha = np.where(crossing, (NEAR_M - z) / (zn - z), 0.0)
        cut = cam + alpha[..., None] * (nxt - cam)
        points = np.concatenate([cam, cut], axis=1)
        valid = np.concatenate([z >= NEAR_M, crossing], axis=1)
        depth = np.where(valid, points[..., 2], 1.0)
        u = intrinsics[0, 0] * points[..., 0] / depth + intrinsics[0, 1] * points[..., 1] / depth
        u = u + intrinsics[0, 2]
        v = intrinsics[1, 1] * points[..., 1] / depth + intrinsics[1, 2]
        big = 1e9
        u_lo = np.floor(np.where(valid, u, big).min(axis=1)) - 1
        u_hi = np.ceil(np.where(valid, u, -big).max(axis=1)) + 2
        v_lo = np.floor(np.where(valid, v, big).min(axis=1)) - 1
        v_hi = np.ceil(np.where(valid, v, -big).max(axis=1)) + 2
        u_lo, u_hi = np.clip(u_lo, 0, width).astype(int), np.clip(u_hi, 0, width).astype(int)
        v_lo, v_hi = np.clip(v_lo, 0, height).astype(int), np.clip(v_hi, 0, height).astype(int)
        nearest = np.where(valid, points[..., 2], np.inf).min(axis=1)
        shown = valid.any(axis=1) & (u_hi > u_lo) & (v_hi > v_lo)
        index = near[shown]
        # Moller-Trumbore with the ray origin fixed: det, u and v are dot products of the ray
        # direction with three vectors per face, t is a constant over det.
        e1, e2, tvec = f.e1[index], f.e2[index], origin - f.v0[index]
        qvec = np.cross(tvec, e1)
        mats = np.stack([np.cross(e2, e1), np.cross(e2, tvec), qvec], axis=2)
        numerators = np.einsum("ij,ij->i", e2, qvec)
        boxes = np.stack([v_lo[shown], v_hi[shown], u_lo[shown], u_hi[shown]], axis=1)
        nearest = nearest[shown]
        for k in np.argsort(nearest):
            yield (
                index[k],
                boxes[k],
                nearest[k],
                mats[k],
                numerators[k],
                bool(f.parallelogram[index[k]]),
            )

    def _sky(self, rays: np.ndarray) -> np.ndarray:
        direction = rays / np.linalg.norm(rays, axis=1, keepdims=True)
        up = -direction[:, 1]
        horizon = np.array([0.78, 0.83, 0.9])
        zenith = np.array([0.42, 0.58, 0.86])
        haze = np.array([0.55, 0.53, 0.5])
        w = np.clip(up * 2.5, 0.0, 1.0)[:, None]
        colour = horizon * (1 - w) + zenith * w
        lift = np.maximum(up, 0.0) + 0.15
        clouds = fbm(
            direction[:, 0] / lift * 3,
            direction[:, 2] / lift * 3,
            self.sky_seed,
            np.full(len(up), 1e-3),
            (1.0, 0.4),
            (0.6, 0.4),
        )
        cover = np.clip((clouds - 0.5) * 2.5, 0.0, 1.0)[:, None] * 0.6
        colour = colour * (1 - cover) + cover * 0.95
        below = np.clip(-up * 20.0, 0.0, 1.0)[:, None]
        return colour * (1 - below) + haze * below

    def _shade(self, face, t, rays, origin, focal) -> np.ndarray:
        f = self.faces
        points = origin + t[:, None] * rays
        offset = points - f.v0[face]
        u = np.einsum("ij,ij->i", offset, self._dual[face, 0])
        v = np.einsum("ij,ij->i", offset, self._dual[face, 1])
        normal = self._normal[face]
        ray_length = np.linalg.norm(rays, axis=1)
        cosine = np.abs(np.einsum("ij,ij->i", normal, rays)) / ray_length
        hits = _Hits(
            face=face,
            points=points,
            a=u * self._lengths[face, 0],
            b=v * self._lengths[face, 1],
            u=u,
            v=v,
            footprint=t * ray_length / (focal * np.maximum(cosine, 0.05)),
            seed=f.seed[face],
            normal=normal,
        )
        sun = normal @ _SUN
        sun = np.where(f.two_sided[face], np.abs(sun), np.maximum(sun, 0.0))
        # Sorted by material, each shader works on a contiguous slice (views, not copies).
        order = np.argsort(f.material[face], kind="stable")
        hits = hits.subset(order)
        bounds = np.searchsorted(f.material[hits.face], np.arange(len(_SHADERS) + 1))
        albedo = np.empty((len(face), 3))
        for mat, shader in _SHADERS.items():
            part = slice(bounds[mat], bounds[mat + 1])
            if part.stop > part.start:
                albedo[order[part]] = shader(f, hits.subset(part))
        return albedo * (_AMBIENT + _DIFFUSE * sun)[:, None]


@dataclass
class _Hits:
    """What the shaders need per hit pixel: surface point, face coordinates, pixel footprint."""

    face: np.ndarray
    points: np.ndarray
    a: np.ndarray  # metres along e1
    b: np.ndarray  # metres along e2
    u: np.ndarray
    v: np.ndarray
    footprint: np.ndarray  # metres one pixel covers on the surface
    seed: np.ndarray
    normal: np.ndarray

    def subset(self, selection: np.ndarray) -> _Hits:
        return _Hits(
            **{k.name: getattr(self, k.name)[selection] for k in dataclasses.fields(self)}
        )


# ---------------------------------------------------------------- textures


_LATTICE_SIZE = 256
_LATTICE = np.random.default_rng(20240527).random(_LATTICE_SIZE * _LATTICE_SIZE)


def check_pixel_samples(samples: int) -> None:
    """Raise a one-line ``ValueError`` unless ``samples`` (rays a pixel side) is odd and >= 1.

    Odd, so that one of the rays runs through the pixel's centre and gives its depth.
    """
    if not isinstance(samples, int) or samples < 1 or samples % 2 == 0:
        raise ValueError(f"pixel_samples must be an odd number >= 1, got {samples!r}")


def value_noise(x: np.ndarray, y: np.ndarray, seed: np.ndarray | int) -> np.ndarray:
    """Smooth lattice noise in [0, 1], a pure function of the coordinates and the seed.

    Lattice values come from one fixed random table that tiles every 256 cells; the seed
    shifts the table, so faces with different seeds show different patterns.
    """
    xf, yf = np.floor(x), np.floor(y)
    fx, fy = x - xf, y - yf
    seed = np.asarray(seed, dtype=np.int64)
    mask = _LATTICE_SIZE - 1
    ix = (xf.astype(np.int64) + seed * 7919) & mask
    iy = (yf.astype(np.int64) + seed * 104729) & mask
    ix1, row, row1 = (ix + 1) & mask, iy * _LATTICE_SIZE, ((iy + 1) & mask) * _LATTICE_SIZE
    sx = fx * fx * (3 - 2 * fx)
    sy = fy * fy * (3 - 2 * fy)
    top = _LATTICE[row + ix] * (1 - sx) + _LATTICE[row + ix1] * sx
    bottom = _LATTICE[row1 + ix] * (1 - sx) + _LATTICE[row1 + ix1] * sx
    return top * (1 - sy) + bottom * sy


def fbm(x, y, seed, footprint, wavelengths, amplitudes) -> np.ndarray:
    """Octaves of value noise in [0, 1]; an octave fades to its mean below 8 pixels a period."""
    total = np.zeros_like(x, dtype=np.float64)
    for k, (wavelength, amplitude) in enumerate(zip(wavelengths, amplitudes, strict=True)):
        weight = np.clip(wavelength / footprint / 4.0 - 1.0, 0.0, 1.0)
        noise = value_noise(x / wavelength, y / wavelength, np.asarray(seed) + 7919 * k)
        total += amplitude * (weight * noise + (1 - weight) * 0.5)
    return total / sum(amplitudes)


def _band(x: np.ndarray, half_width: float, blur: np.ndarray) -> np.ndarray:
    """Coverage of a pixel ``blur`` wide by the band ``|x| < half_width`` (box filtered)."""
    blur = np.maximum(blur, 1e-4)
    lo = np.clip((x + half_width) / blur + 0.5, 0.0, 1.0)
    hi = np.clip((half_width - x) / blur + 0.5, 0.0, 1.0)
    return lo + hi - 1.0


def _periodic_band(x, period, start, stop, blur) -> np.ndarray:
    """Coverage of ``start <= x mod period < stop`` (box filtered, fading to its mean)."""
    phase = np.mod(x - 0.5 * (start + stop), period)
    phase = np.where(phase > period / 2, phase - period, phase)
    covered = np.clip(_band(phase, 0.5 * (stop - start), blur), 0.0, 1.0)
    mean = (stop - start) / period
    fade = np.clip(period / np.maximum(blur, 1e-4) / 4.0 - 1.0, 0.0, 1.0)
    return fade * covered + (1 - fade) * mean


def _shade_ground(f: _Faces, hits: _Hits) -> np.ndarray:
    extra = f.extra[hits.face]
    u, v, points, seed, footprint = hits.u, hits.v, hits.points, hits.seed, hits.footprint
    s = extra[:, 0] + u * extra[:, 2] + v * extra[:, 4]
    lat = np.abs(extra[:, 1] + u * extra[:, 3] + v * extra[:, 5])
    grain = fbm(points[:, 0], points[:, 2], seed, footprint, (4.0, 1.0, 0.3), (0.45, 0.35, 0.2))
    road = np.array([0.33, 0.33, 0.34]) * (0.75 + 0.5 * grain)[:, None]
    pavement = np.array([0.58, 0.56, 0.53]) * (0.85 + 0.3 * grain)[:, None]
    verge = np.array([0.36, 0.42, 0.24]) * (0.6 + 0.8 * grain)[:, None]
    on_road = np.clip(_band(lat, ROAD_HALF_WIDTH, footprint), 0, 1)[:, None]
    on_pavement = np.clip(_band(lat, PAVEMENT_EDGE, footprint), 0, 1)[:, None]
    colour = verge * (1 - on_pavement) + pavement * on_pavement
    colour = colour * (1 - on_road) + road * on_road
    paint = np.clip(_band(lat - LANE_LINE, LINE_HALF_WIDTH, footprint), 0, 1)
    dash = _periodic_band(s, DASH_PERIOD, 0.0, DASH_LENGTH, footprint)
    paint = np.maximum(paint, np.clip(_band(lat, LINE_HALF_WIDTH, footprint), 0, 1) * dash)
    kerb = np.clip(_band(lat - ROAD_HALF_WIDTH - KERB_WIDTH / 2, KERB_WIDTH / 2, footprint), 0, 1)
    paint = np.maximum(paint * 0.9, kerb * 0.75)[:, None]
    return colour * (1 - paint) + np.array([0.88, 0.88, 0.86]) * paint


def _shade_building(f: _Faces, hits: _Hits) -> np.ndarray:
    """Walls with a grid of windows on the vertical faces, counted from the roof line."""
    face, footprint, seed = hits.face, hits.footprint, hits.seed
    extra = f.extra[face]
    along = np.einsum("ij,ij->i", hits.points - f.v0[face], f.horizontal[face])
    down = hits.points[:, 1] - extra[:, 2]
    vertical = np.abs(hits.normal[:, 1]) < 0.5
    grain = fbm(along, down, seed, footprint, (2.0, 0.5), (0.6, 0.4))
    wall = f.colour[face] * (0.85 + 0.3 * grain)[:, None]
    columns = _periodic_band(along, extra[:, 0], 0.3 * extra[:, 0], 0.7 * extra[:, 0], footprint)
    rows = _periodic_band(down, extra[:, 1], 0.35 * extra[:, 1], 0.75 * extra[:, 1], footprint)
    window = (columns * rows * vertical)[:, None]
    tint = 0.8 + 0.4 * value_noise(along / 7.0, down / 5.0, seed)
    glass = np.array([0.16, 0.19, 0.24]) * tint[:, None]
    return wall * (1 - window) + glass * window


def _shade_plain(wavelengths, amplitudes, contrast):
    def shader(f: _Faces, hits: _Hits) -> np.ndarray:
        grain = fbm(hits.a, hits.b, hits.seed, hits.footprint, wavelengths, amplitudes)
        return f.colour[hits.face] * (1 - contrast / 2 + contrast * grain)[:, None]

    return shader


_SHADERS = {
    GROUND: _shade_ground,
    BUILDING: _shade_building,
    CAR_BODY: _shade_plain((1.0, 0.25), (0.7, 0.3), 0.25),
    CAR_GLASS: _shade_plain((0.8, 0.2), (0.7, 0.3), 0.4),
    POLE: _shade_plain((0.5, 0.12), (0.6, 0.4), 0.3),
    TRUNK: _shade_plain((0.3, 0.08), (0.6, 0.4), 0.5),
    FOLIAGE: _shade_plain((1.2, 0.35, 0.12), (0.45, 0.35, 0.2), 0.9),
}


# ---------------------------------------------------------------- placement


GROUND_OFFSETS = (
    -40.0,
    -15.0,
    -PAVEMENT_EDGE,
    -ROAD_HALF_WIDTH,
    0.0,
    ROAD_HALF_WIDTH,
    PAVEMENT_EDGE,
    15.0,
    40.0,
)
GROUND_STEP_M = 4


def _add_ground(faces: _FaceList, street: _Street, seed: int) -> None:
    """Lay a ribbon of triangles under the centreline, narrower inside tight bends."""
    rows = np.arange(0, len(street.points), GROUND_STEP_M)
    if rows[-1] != len(street.points) - 1:
        rows = np.append(rows, len(street.points) - 1)
    offsets = np.array(GROUND_OFFSETS)
    grid = []
    coords = []
    for i in rows:
        radius = 1.0 / max(abs(street.curvature[i]), 1e-6)
        inner = np.sign(street.curvature[i])
        limit = max(0.8 * radius, 3.0)
        lat = np.where(offsets * inner > 0, np.clip(offsets, -limit, limit), offsets)
        grid.append(street.ground[i] + lat[:, None] * street.side[i])
        coords.append(np.stack([np.full(lat.size, street.arclength[i]), lat], axis=1))
    grid = np.array(grid)
    coords = np.array(coords)
    for r in range(len(rows) - 1):
        for c in range(len(offsets) - 1):
            for tri in (
                ((r, c), (r + 1, c), (r + 1, c + 1)),
                ((r, c), (r + 1, c + 1), (r, c + 1)),
            ):
                p = [grid[i, j] for i, j in tri]
                q = [coords[i, j] for i, j in tri]
                extra = np.concatenate([q[0], q[1] - q[0], q[2] - q[0]])
                faces.add(
                    p[0],
                    p[1] - p[0],
                    p[2] - p[0],
                    GROUND,
                    np.zeros(3),
                    seed,
                    parallelogram=False,
                    two_sided=True,
                    extra=extra,
                )


def _axes_at(street: _Street, i: int, yaw: float = 0.0) -> np.ndarray:
    """Right-handed box axes (forward, side, down) along the street at sample ``i``."""
    c, s = np.cos(yaw), np.sin(yaw)
    forward = c * street.tangent[i] + s * street.side[i]
    side = np.array([forward[2], 0.0, -forward[0]])
    return np.array([forward, side, [0.0, 1.0, 0.0]])


def _spot(street: _Street, s: float, lateral: float) -> tuple[int, np.ndarray]:
    i = int(np.clip(np.searchsorted(street.arclength, s), 0, len(street.points) - 1))
    return i, street.ground[i] + lateral * street.side[i]


def _plan_buildings(objects: list, street: _Street, side: float, rng: np.random.Generator) -> None:
    s = street.arclength[0] + rng.uniform(0.0, 8.0)
    while s < street.arclength[-1]:
        length = rng.uniform(8.0, 24.0)
        depth, height = rng.uniform(8.0, 14.0), rng.uniform(5.0, 18.0)
        setback = rng.uniform(PAVEMENT_EDGE + 0.2, PAVEMENT_EDGE + 3.5)
        i, base = _spot(street, s + length / 2, side * (setback + depth / 2))
        axes = _axes_at(street, i)
        half = np.array([length / 2, depth / 2, height / 2 + 0.5])
        centre = base - np.array([0.0, height / 2 - 0.5, 0.0])
        colour = rng.uniform(0.4, 0.85, 3)
        extra = np.array(
            [rng.uniform(2.5, 4.0), rng.uniform(2.8, 3.4), centre[1] - half[2], 0, 0, 0]
        )
        seed = int(rng.integers(1 << 30))
        objects.append(
            (
                _footprint(centre, axes[:2], half),
                PAVEMENT_EDGE - 1.0,
                _box_adder(centre, axes, half, BUILDING, colour, seed, extra),
            )
        )
        s += length + (rng.uniform(12.0, 25.0) if rng.random() < 0.15 else rng.uniform(0.0, 5.0))


def _plan_cars(objects: list, street: _Street, side: float, rng: np.random.Generator) -> None:
    s = street.arclength[0] + rng.uniform(0.0, 10.0)
    while s < street.arclength[-1]:
        if rng.random() < 0.25:
            s += rng.uniform(15.0, 40.0)
            continue
        length, width = rng.uniform(3.8, 4.8), rng.uniform(1.7, 1.9)
        i, base = _spot(street, s + length / 2, side * rng.uniform(4.4, 5.0))
        axes = _axes_at(street, i, rng.uniform(-0.05, 0.05))
        body_half = np.array([length / 2, width / 2, 0.5])
        body = base - np.array([0.0, 0.75, 0.0])
        cabin_half = np.array([0.28 * length, 0.45 * width, 0.26])
        cabin = body - np.array([0.0, 0.5 + 0.26, 0.0]) - 0.05 * length * axes[0]
        colour = rng.uniform(0.1, 0.9, 3)
        seed = int(rng.integers(1 << 30))

        def add(
            faces,
            body=body,
            cabin=cabin,
            axes=axes,
            body_half=body_half,
            cabin_half=cabin_half,
            colour=colour,
            seed=seed,
        ):
            faces.add_box(body, axes, body_half, CAR_BODY, colour, seed)
            faces.add_box(
                cabin, axes, cabin_half, CAR_GLASS, np.array([0.2, 0.23, 0.27]), seed + 1
            )

        objects.append((_footprint(body, axes[:2], body_half), 2.8, add))
        s += length + rng.uniform(1.0, 8.0)


def _plan_poles_and_trees(
    objects: list, street: _Street, side: float, rng: np.random.Generator
) -> None:
    s = street.arclength[0] + rng.uniform(0.0, 20.0)
    while s < street.arclength[-1]:
        i, base = _spot(street, s, side * rng.uniform(6.8, 7.4))
        axes = _axes_at(street, i)
        seed = int(rng.integers(1 << 30))
        if rng.random() < 0.5:
            half = np.array([0.08, 0.08, 3.5])
            centre = base - np.array([0.0, 2.5, 0.0])
            objects.append(
                (
                    _footprint(centre, axes[:2], half),
                    2.8,
                    _box_adder(centre, axes, half, POLE, np.array([0.5, 0.5, 0.52]), seed),
                )
            )
        else:
            trunk_half = np.array([0.15, 0.15, 1.75])
            trunk = base - np.array([0.0, 0.75, 0.0])
            size = rng.uniform(1.0, 1.7)
            crown_half = np.array([size, size, size * 0.9])
            crown = base - np.array([0.0, 2.5 + crown_half[2], 0.0])
            green = np.array([0.2, 0.42, 0.14]) * rng.uniform(0.7, 1.2)

            def add(
                faces,
                trunk=trunk,
                crown=crown,
                axes=axes,
                trunk_half=trunk_half,
                crown_half=crown_half,
                green=green,
                seed=seed,
            ):
                faces.add_box(trunk, axes, trunk_half, TRUNK, np.array([0.36, 0.26, 0.16]), seed)
                faces.add_box(crown, axes, crown_half, FOLIAGE, green, seed + 1)

            objects.append((_footprint(crown, axes[:2], crown_half), 2.8, add))
        s += rng.uniform(10.0, 30.0)


def _box_adder(centre, axes, half, material, colour, seed, extra=None):
    def add(faces: _FaceList) -> None:
        faces.add_box(centre, axes, half, material, colour, seed, extra=extra)

    return add
