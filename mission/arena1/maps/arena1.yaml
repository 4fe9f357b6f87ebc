image: arena1.pgm
mode: trinary
resolution: 0.05
origin: [-0.9500000000000028, -4.450000000000001, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
