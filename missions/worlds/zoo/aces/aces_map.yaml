image: aces_map.png
resolution: 0.05
origin: [-27.400000000000002, -48.6, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
mode: trinary
# navexec-image: bytes=33682 sha256=6420e741b33c9d13cc2381ba9c22a5367ff73cc8cdb206ac00db3d71a5f68b66
