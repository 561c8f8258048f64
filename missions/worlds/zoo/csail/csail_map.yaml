image: csail_map.png
resolution: 0.05
origin: [-12.5, -41.25, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
mode: trinary
# navexec-image: bytes=42295 sha256=09f913bd2c6c9b0e9734dcca0241ac36fd3d5c2180ce24b152c973d36310910b
