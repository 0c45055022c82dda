"""Generate tag36h11_0.png, the AprilTag texture on every object's camera-side plate.

tag36h11 id 0 drawn by OpenCV (8 x 8 cells: 6 x 6 data + the black border), with one white
cell of margin on each side so the detector finds the black square's outer edge: on a plate
of side PLATE_SIZE the black square is 8/10 of it (tipdrake.objects.TAG_SIZE).
Drake maps the whole image onto every face of a Box visual, so a thin plate shows it cleanly.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

CELL_PX = 32
MARKER_CELLS = 8
MARGIN_CELLS = 1


def make_tag_image(tag_id: int = 0) -> np.ndarray:
    """Grayscale tag image with a white margin, CELL_PX pixels per cell."""
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
    marker = cv2.aruco.generateImageMarker(dictionary, tag_id, MARKER_CELLS * CELL_PX)
    margin = MARGIN_CELLS * CELL_PX
    return cv2.copyMakeBorder(
        marker, margin, margin, margin, margin, cv2.BORDER_CONSTANT, value=255
    )


def main() -> None:
    out = Path(__file__).with_name("tag36h11_0.png")
    image = make_tag_image(0)
    cv2.imwrite(str(out), cv2.cvtColor(image, cv2.COLOR_GRAY2BGR))
    print(f"wrote {out} ({image.shape[1]} x {image.shape[0]} px, {np.mean(image < 128):.2f} black)")


if __name__ == "__main__":
    main()
