"""Closest obstacle features: the convex-mesh path agrees with the exact box on faces."""

from __future__ import annotations

import numpy as np

import invqp
from invqp.constraints.pairs import closest_features

CENTRE = np.array([0.5, 0.0, 0.3])


def test_mesh_cube_faces_match_the_box() -> None:
    """A cube given as a convex mesh has the box's plane features in front of its faces."""
    corners = np.array([[x, y, z] for x in (-0.1, 0.1) for y in (-0.1, 0.1) for z in (-0.1, 0.1)])
    mesh = invqp.Obstacle("m", invqp.ConvexMesh(corners), invqp.Static(CENTRE))
    box = invqp.Obstacle("b", invqp.Box((0.2, 0.2, 0.2)), invqp.Static(CENTRE))
    points = np.array([[0.5, 0.02, 0.6], [0.75, 0.05, 0.32], [0.45, -0.4, 0.25]])
    fm = closest_features(mesh, CENTRE, points)
    fb = closest_features(box, CENTRE, points)
    assert fm.planar.all() and fb.planar.all()
    np.testing.assert_allclose(fm.ref, fb.ref, atol=1e-9)
    np.testing.assert_allclose(fm.normal, fb.normal, atol=1e-9)


def test_box_regions_give_plane_line_and_point() -> None:
    """Face, edge and vertex regions of a box give a plane, a line and a point feature."""
    box = invqp.Obstacle("b", invqp.Box((0.2, 0.2, 0.2)), invqp.Static(CENTRE))
    points = CENTRE + np.array([[0.0, 0.0, 0.3], [0.3, 0.0, 0.3], [0.3, 0.3, 0.3]])
    f = closest_features(box, CENTRE, points)
    assert f.planar.tolist() == [True, False, False]
    ranks = [int(round(np.trace(P))) for P in f.projector]
    assert ranks == [1, 2, 3]  # nnᵀ, I − aaᵀ, I
