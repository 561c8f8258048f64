image: fhw_map.png
resolution: 0.05
origin: [-5.95, -31.150000000000002, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
mode: trinary
# navexec-image: bytes=44586 sha256=ab0a2d5c2024be328f47b28f9f59ffb07a6a40e9aa47cae91a58437d91329ce9
