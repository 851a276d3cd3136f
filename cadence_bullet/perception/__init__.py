"""The slimmable monocular depth network: slimmable layers (``slim``), the network (``network``),
metrics, training (``train``), predictions into an observation cache (``predict``) and the paper's
static-vs-slimmable experiments (``experiments``). Knows nothing of PyBullet: it sees uint8 RGB
arrays and metric depth."""
