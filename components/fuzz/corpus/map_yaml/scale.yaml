image: m.png
mode: scale
resolution: 0.1
origin: [-1.0, 2.0, 0.0]
negate: 1
occupied_thresh: 0.6
free_thresh: 0.2
