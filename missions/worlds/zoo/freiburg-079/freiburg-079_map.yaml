image: freiburg-079_map.png
resolution: 0.05
origin: [-25.6, -9.25, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
mode: trinary
# navexec-image: bytes=16674 sha256=8e37ebf71ccdb8095f9a630e579bcab3da19ada533a9636891765e33c6472904
