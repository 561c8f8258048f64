image: freiburg-101_map.png
resolution: 0.05
origin: [-59.35, -16.400000000000002, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
mode: trinary
# navexec-image: bytes=36695 sha256=cfe3f04e2432e6aeee7be69073efc5924d7652bc4b9cad81fafc5bfb262bb310
