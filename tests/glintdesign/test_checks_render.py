"""The separations ``check`` predicts agree with those measured on a frame rendered by ``glintmarkers.sim``."""

from __future__ import annotations

import numpy as np
import pytest

from glintdesign.checks import CheckSettings
from glintdesign.checks.glints import GlintModel, full_grid
from glintdesign.design import design_layout

render = pytest.importorskip("glintmarkers.sim.render")
scene_module = pytest.importorskip("glintmarkers.sim.scene")


def measured_centroids(image: np.ndarray, predicted: np.ndarray) -> np.ndarray:
    """Background-subtracted, intensity-weighted centroids of the bright blobs around the predicted glints."""
    import cv2

    x0, y0 = np.floor(predicted.min(axis=0) - 10).astype(int)
    x1, y1 = np.ceil(predicted.max(axis=0) + 10).astype(int)
    crop = image[y0:y1, x0:x1].astype(float)
    background = np.median(crop)
    count, labels = cv2.connectedComponents((crop > background + 40).astype(np.uint8), connectivity=8)
    weights = np.clip(crop - background, 0, None)
    ys, xs = np.indices(crop.shape)
    centroids = []
    for label in range(1, count):
        w = np.where(labels == label, weights, 0.0)
        centroids.append([(xs * w).sum() / w.sum() + x0, (ys * w).sum() / w.sum() + y0])
    return np.array(centroids)


@pytest.mark.parametrize("distance, yaw, pitch", [(2.0, 0.0, 0.0), (3.0, 30.0, 10.0), (4.0, -40.0, 20.0)])
def test_predicted_neighbour_separations_within_10_percent_of_the_rendered_frame(distance, yaw, pitch):
    settings = CheckSettings()
    layout = full_grid(design_layout(grid=4, span=240.0)[0]).with_id(0)
    track = scene_module.MarkerTrack.static(layout, (0.0, 0.0, distance), (yaw, pitch, 0.0))
    scene = scene_module.Scene(markers=(track,), gaze=scene_module.GazeTrack.fixed((0.0, 0.0, 1.0)), duration_s=1.0)
    quiet = render.RenderSettings(noise=False, motion_blur=False, lashes=False, spurious=False, corneal_background=False)
    image, _ = render.render_frame(scene, settings.rig, 0.0, np.random.default_rng(0), settings=quiet)

    predicted = GlintModel(settings).images(layout.patches(), np.array([[yaw, pitch, 0.0]]), distance)
    centroids = measured_centroids(image, predicted.pixels[0])
    assert len(centroids) == len(layout.patches())  # every glint resolved in the image
    nearest = np.linalg.norm(predicted.pixels[0][:, None] - centroids[None], axis=-1).argmin(axis=1)
    assert len(set(nearest.tolist())) == len(nearest)
    matched = centroids[nearest]
    measured = np.linalg.norm(matched[:, None] - matched[None], axis=-1)
    separations = predicted.separations_px[0]
    neighbours = separations < 1.5 * separations.min()
    assert neighbours.sum() >= 2 * 24  # 24 horizontal and vertical neighbour pairs of a 4×4 grid, both ways
    assert np.max(np.abs(measured[neighbours] / separations[neighbours] - 1)) < 0.10
