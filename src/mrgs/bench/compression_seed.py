"""The seed's published compression figures: Table 3.1 and the appendix's Tables 1 and 2.

Each entry is codec → ``(R, E, T_c, σ_c, T_d, σ_d)`` (times in ms, E = R / (T_c + T_d),
seed eq. 3.2). The appendix (the seed's paper version) gives no E column; where a value
comes only from it (ACES, the high-resolution Killian grid), E is derived from R, T_c and
T_d with eq. 3.2 and the dataset is listed in :data:`SEED_E_DERIVED`.

Which Killian table is which: the seed labels them inconsistently (Table 3.1c, whose E
values the paper's Table 2 repeats, is captioned "the largest MIT Killian Court dataset"
in the thesis, and the paper's captions were extracted out of order). Their timings decide:
every codec takes 3.9–5.5 times longer on the table headed LZ4 R = 61.9 than on the one
headed LZ4 R = 40.6 (LZ4: 15.02 ms against 2.92 ms), and the grids differ 5.09-fold in size.
So the R = 40.6 table (Table 3.1c) is the 9,732,154-byte low-resolution grid and the R = 61.9
table the 49,561,658-byte high-resolution one; the larger grid also has the larger ratios,
as the seed's text says ratios grow with the map.
"""

from __future__ import annotations

__all__ = ["SEED_BYTES", "SEED_E_DERIVED", "SEED_TABLE", "SMALLER"]

Row = tuple[float, float, float, float, float, float]


def _e(ratio: float, tc: float, sc: float, td: float, sd: float) -> Row:
    """A row of the appendix (no E column), with E from seed eq. 3.2."""
    return (ratio, ratio / (tc + td), tc, sc, td, sd)


#: Grid sizes as the seed gives them (Fig. 3.3): whole PGM files, header included.
SEED_BYTES: dict[str, int] = {"intel": 753_078, "aces": 1_280_342, "csail": 1_929_232,
                              "killian-low": 9_732_154, "killian-high": 49_561_658}

#: The datasets of the seed's Fig. 3.5 ("the three smaller datasets").
SMALLER: tuple[str, ...] = ("intel", "aces", "csail")

#: Datasets whose seed E is derived from R, T_c and T_d (the appendix has no E column).
SEED_E_DERIVED: frozenset[str] = frozenset({"aces", "killian-high"})

SEED_TABLE: dict[str, dict[str, Row]] = {
    # Table 3.1a (Intel) and 3.1b (MIT CSAIL); the appendix's Table 1a/1c repeat them
    "intel": {
        "deflate": (27.727, 1.675, 15.130, 1.179, 1.423, 0.140),
        "deflate-fast": (18.474, 3.136, 4.503, 0.736, 1.388, 0.241),
        "deflate-slow": (31.633, 0.293, 106.519, 4.167, 1.306, 0.195),
        "lz4": (11.741, 13.616, 0.452, 0.064, 0.410, 0.064),
        "lz4hc": (22.850, 0.255, 89.312, 3.721, 0.241, 0.028),
        "lzma": (31.920, 0.248, 126.282, 7.315, 2.364, 0.287),
        "lzma-fast": (29.825, 1.524, 17.080, 1.156, 2.487, 0.181),
        "lzma-slow": (34.029, 0.147, 229.789, 13.086, 2.290, 0.242),
        "quicklz": (10.519, 5.355, 1.222, 0.153, 0.742, 0.069),
        "snappy": (10.807, 8.427, 0.753, 0.128, 0.529, 0.100),
    },
    # the appendix's Table 1b
    "aces": {
        "deflate": _e(30.4135, 24.7584, 1.49278, 2.27353, 0.329637),
        "deflate-fast": _e(19.573, 8.26037, 1.6616, 2.41425, 0.444267),
        "deflate-slow": _e(35.4023, 165.532, 5.24992, 1.91064, 0.341901),
        "lz4": _e(12.5734, 0.737898, 0.118167, 0.656754, 0.0954742),
        "lz4hc": _e(25.8623, 129.498, 9.9717, 0.381131, 0.0711197),
        "lzma": _e(34.815, 187.78, 10.3723, 3.60015, 0.352538),
        "lzma-fast": _e(32.8633, 27.4526, 1.42182, 4.04572, 0.499422),
        "lzma-slow": _e(37.7465, 327.663, 11.5554, 3.62876, 0.431443),
        "quicklz": _e(10.9759, 2.11142, 0.243054, 1.29769, 0.127622),
        "snappy": _e(11.3352, 1.20599, 0.12735, 0.841902, 0.108266),
    },
    "csail": {
        "deflate": (43.274, 1.383, 27.927, 1.203, 3.370, 0.172),
        "deflate-fast": (26.818, 2.269, 9.100, 0.382, 2.717, 0.178),
        "deflate-slow": (49.205, 0.330, 146.207, 1.760, 3.027, 0.069),
        "lz4": (18.236, 12.129, 0.779, 0.052, 0.725, 0.090),
        "lz4hc": (35.953, 0.200, 179.027, 2.698, 0.432, 0.087),
        "lzma": (48.763, 0.239, 200.306, 11.911, 4.142, 0.302),
        "lzma-fast": (45.522, 1.211, 33.280, 0.448, 4.304, 0.105),
        "lzma-slow": (53.088, 0.153, 342.213, 8.815, 4.019, 0.261),
        "quicklz": (15.359, 3.898, 2.533, 0.117, 1.407, 0.088),
        "snappy": (13.387, 5.930, 1.250, 0.059, 1.008, 0.048),
    },
    # Table 3.1c (with E); the appendix's Table 2 repeats it without E
    "killian-low": {
        "deflate": (94.044, 0.721, 111.906, 1.738, 18.610, 0.492),
        "deflate-fast": (52.831, 1.000, 41.207, 3.083, 11.647, 0.846),
        "deflate-slow": (103.676, 0.310, 316.500, 5.208, 17.499, 0.717),
        "lz4": (40.553, 7.093, 2.920, 0.198, 2.797, 0.406),
        "lz4hc": (72.116, 0.101, 710.753, 32.165, 1.992, 0.147),
        "lzma": (110.622, 0.163, 663.896, 15.645, 13.595, 0.527),
        "lzma-fast": (102.493, 0.657, 141.536, 1.216, 14.580, 0.316),
        "lzma-slow": (121.472, 0.095, 1269.680, 158.155, 14.937, 1.938),
        "quicklz": (29.856, 1.508, 14.027, 2.274, 5.774, 0.612),
        "snappy": (16.951, 1.647, 5.192, 0.751, 5.101, 0.492),
    },
    # the appendix's Table 2, the other Killian table (see the module docstring)
    "killian-high": {
        "deflate": _e(149.383, 614.592, 24.0875, 110.101, 4.45021),
        "deflate-fast": _e(77.6953, 242.236, 21.732, 65.1652, 7.47955),
        "deflate-slow": _e(156.064, 1375.26, 50.3694, 109.791, 5.90444),
        "lz4": _e(61.8855, 15.0167, 2.04569, 15.9073, 2.94617),
        "lz4hc": _e(102.05, 3928.3, 86.8325, 12.4447, 1.46376),
        "lzma": _e(183.704, 3685.39, 150.48, 75.4362, 6.84588),
        "lzma-fast": _e(165.082, 776.456, 20.6407, 83.2567, 6.06081),
        "lzma-slow": _e(193.595, 4995.91, 386.814, 63.4425, 5.07394),
        "quicklz": _e(40.063, 53.632, 2.382, 21.701, 1.365),
        "snappy": _e(18.400, 17.986, 0.799, 23.335, 1.080),
    },
}
