"""The slimmable monocular depth network: layers, network, metrics, training. Knows nothing of
PyBullet: it sees uint8 RGB arrays and metric depth."""
