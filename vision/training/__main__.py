"""``python -m vision.training``: train the default (pixel-wise, contract v2) crop/weed model.

python -m vision.training                          # vision/models/crop_weed_v2.onnx, seed 0
python -m vision.training --out /tmp/m.onnx --train-seeds 1-12 --steps 200

The object-wise model of contract v1 is trained by ``python -m vision.training.objectwise``.
"""

from vision.training.pixelwise import main

if __name__ == "__main__":
    raise SystemExit(main())
