"""The view's values as Foxglove messages (``foxglove.messages``), one to one.

:func:`scene_entity` turns a :class:`apf_view.core.scene.Entity` into a ``SceneEntity`` with the
same id, frame, time, and each shape as the primitive of the same pose, size and colour (a
:class:`~apf_view.core.scene.Polyline` a line strip, or loop; a
:class:`~apf_view.core.scene.Label` a billboard text). :func:`point_cloud` wraps a cloud's bytes
without copying them point by point; :func:`frame_transform` is one ``odom`` -> body transform.
"""

from __future__ import annotations

from collections.abc import Iterable

from foxglove.messages import (
    ArrowPrimitive,
    Color,
    CubePrimitive,
    CylinderPrimitive,
    FrameTransform,
    FrameTransforms,
    LinePrimitive,
    LinePrimitiveLineType,
    PackedElementField,
    PackedElementFieldNumericType,
    Point3,
    PointCloud,
    Pose,
    Quaternion,
    SceneEntity,
    SceneEntityDeletion,
    SceneEntityDeletionType,
    SceneUpdate,
    SpherePrimitive,
    TextPrimitive,
    Timestamp,
    TriangleListPrimitive,
    Vector3,
)
import numpy as np

from apf_view.core import scene as sc


def timestamp(t_ns: int) -> Timestamp:
    """A Foxglove timestamp of ``t_ns`` ns (>= 0)."""
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    return Timestamp(sec, nsec)


def _color(c: sc.Color) -> Color:
    return Color(r=c[0], g=c[1], b=c[2], a=c[3])


def _vector(v: sc.Vec3) -> Vector3:
    return Vector3(x=v[0], y=v[1], z=v[2])


def _pose(p: sc.Pose) -> Pose:
    x, y, z, w = p.orientation
    return Pose(position=_vector(p.position), orientation=Quaternion(x=x, y=y, z=z, w=w))


def _points(points: np.ndarray) -> list[Point3]:
    return [Point3(x=float(x), y=float(y), z=float(z)) for x, y, z in points]


def scene_entity(entity: sc.Entity) -> SceneEntity:
    """The ``SceneEntity`` of ``entity`` (kept until replaced or deleted: no lifetime)."""
    cubes, spheres, cylinders, arrows, lines, triangles, texts = [], [], [], [], [], [], []
    for s in entity.shapes:
        if isinstance(s, sc.Box):
            cubes.append(CubePrimitive(pose=_pose(s.pose), size=_vector(s.size),
                                       color=_color(s.color)))
        elif isinstance(s, sc.Ball):
            spheres.append(SpherePrimitive(pose=_pose(s.pose), size=_vector(s.size),
                                           color=_color(s.color)))
        elif isinstance(s, sc.Cylinder):
            cylinders.append(CylinderPrimitive(pose=_pose(s.pose), size=_vector(s.size),
                                               bottom_scale=1.0, top_scale=1.0,
                                               color=_color(s.color)))
        elif isinstance(s, sc.Arrow):
            arrows.append(ArrowPrimitive(pose=_pose(s.pose), shaft_length=s.shaft_length,
                                         shaft_diameter=s.shaft_diameter,
                                         head_length=s.head_length,
                                         head_diameter=s.head_diameter, color=_color(s.color)))
        elif isinstance(s, sc.Polyline):
            kind = LinePrimitiveLineType.LineLoop if s.closed else LinePrimitiveLineType.LineStrip
            lines.append(LinePrimitive(type=kind, pose=_pose(sc.Pose((0.0, 0.0, 0.0))),
                                       thickness=s.thickness, scale_invariant=False,
                                       points=_points(s.points), color=_color(s.color)))
        elif isinstance(s, sc.Triangles):
            triangles.append(TriangleListPrimitive(pose=_pose(sc.Pose((0.0, 0.0, 0.0))),
                                                   points=_points(s.points),
                                                   color=_color(s.color)))
        elif isinstance(s, sc.Label):
            texts.append(TextPrimitive(pose=_pose(s.pose), billboard=True,
                                       font_size=s.font_size, scale_invariant=False,
                                       color=_color(s.color), text=s.text))
        else:
            raise TypeError(f'unknown shape {type(s).__name__}')
    return SceneEntity(timestamp=timestamp(entity.t_ns), frame_id=entity.frame_id, id=entity.id,
                       frame_locked=False, cubes=cubes, spheres=spheres, cylinders=cylinders,
                       arrows=arrows, lines=lines, triangles=triangles, texts=texts)


def scene_update(entities: Iterable[sc.Entity], t_ns: int, replace: bool = False) -> SceneUpdate:
    """A ``SceneUpdate`` of ``entities``; with ``replace``, it first deletes every entity of
    its topic (so that obstacles that went away disappear)."""
    deletions = [SceneEntityDeletion(timestamp=timestamp(t_ns),
                                     type=SceneEntityDeletionType.All)] if replace else []
    return SceneUpdate(deletions=deletions, entities=[scene_entity(e) for e in entities])


def point_cloud(t_ns: int, frame_id: str, fields: list[tuple[str, int, int]], point_step: int,
                data: bytes) -> PointCloud:
    """A ``PointCloud`` of ``data`` (points of ``point_step`` bytes, little-endian) in
    ``frame_id``; ``fields`` as :func:`apf_view.core.series.packed_fields` gives them."""
    return PointCloud(timestamp=timestamp(t_ns), frame_id=frame_id,
                      pose=_pose(sc.Pose((0.0, 0.0, 0.0))), point_stride=point_step,
                      fields=[PackedElementField(name=n, offset=o, type=_NUMERIC_TYPES[t])
                              for n, o, t in fields],
                      data=data)


_NUMERIC_TYPES = {t.value: t for t in (
    PackedElementFieldNumericType.Uint8, PackedElementFieldNumericType.Int8,
    PackedElementFieldNumericType.Uint16, PackedElementFieldNumericType.Int16,
    PackedElementFieldNumericType.Uint32, PackedElementFieldNumericType.Int32,
    PackedElementFieldNumericType.Float32, PackedElementFieldNumericType.Float64)}
"""Foxglove's numeric types by their number (apf_view.core.series.POINT_FIELD_TYPES)."""

XYZ_FIELDS = [('x', 0, 7), ('y', 4, 7), ('z', 8, 7)]
"""Packed fields of ``float32`` x, y, z at offsets 0, 4, 8 (7: FLOAT32)."""


def xyz_cloud(t_ns: int, frame_id: str, points: np.ndarray) -> PointCloud:
    """A ``PointCloud`` of ``points`` (K, 3) m as float32 x, y, z."""
    data = np.ascontiguousarray(points, dtype='<f4').tobytes()
    return point_cloud(t_ns, frame_id, XYZ_FIELDS, 12, data)


def frame_transforms(t_ns: int, parent: str, children: Iterable[tuple[str, sc.Pose]]
                     ) -> FrameTransforms:
    """``parent`` -> each child frame at ``t_ns``, the child's pose in ``parent``."""
    out = []
    for child, pose in children:
        x, y, z, w = pose.orientation
        out.append(FrameTransform(timestamp=timestamp(t_ns), parent_frame_id=parent,
                                  child_frame_id=child, translation=_vector(pose.position),
                                  rotation=Quaternion(x=x, y=y, z=z, w=w)))
    return FrameTransforms(transforms=out)
