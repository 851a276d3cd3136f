"""Stand-ins that Ray's processes import instead of a broken package (see cluster.import_ray)."""
