#!/usr/bin/env python3
"""Reads a run's TensorBoard events with the `tensorboard` package's own reader and prints what
it found as one JSON object, for the live test of the events maps writes natively
(crates/maps-experiment/tests/tensorboard_live.rs):

    {"scalars": {tag: [[step, value], ...]},
     "images": [{"tag", "step", "width", "height", "png": [width, height, mode]}, ...]}

`width` and `height` are the Summary.Image fields as TensorBoard reads them; `png` is the
encoded image decoded with Pillow (TensorBoard's own dependency).

    python3 python/tensorboard_events.py RUN_DIR_OR_EVENT_FILE

Exits 3 when the `tensorboard` package is not installed (scripts/setup.sh installs it), so that
a caller can tell a missing package from a bad file.
"""

import io
import json
import sys


def main() -> int:
    try:
        from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
    except ImportError as e:
        print(f"tensorboard is not installed: {e}", file=sys.stderr)
        return 3
    from PIL import Image

    if len(sys.argv) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    # Keep every event of every kind (the defaults keep a sample of some).
    acc = EventAccumulator(sys.argv[1], size_guidance={"scalars": 0, "images": 0})
    acc.Reload()
    tags = acc.Tags()
    scalars = {
        tag: [[e.step, e.value] for e in acc.Scalars(tag)] for tag in tags.get("scalars", [])
    }
    images = []
    for tag in tags.get("images", []):
        for e in acc.Images(tag):
            png = Image.open(io.BytesIO(e.encoded_image_string))
            png.load()
            images.append(
                {
                    "tag": tag,
                    "step": e.step,
                    "width": e.width,
                    "height": e.height,
                    "png": [png.width, png.height, png.mode],
                }
            )
    print(json.dumps({"scalars": scalars, "images": images}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
