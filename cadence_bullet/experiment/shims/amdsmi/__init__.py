"""A missing ``amdsmi``: zeus installs the AMD SMI bindings, whose import raises KeyError (not
ImportError) where libamd_smi.so is absent, and Ray's GPU detection, which catches only
ImportError, then kills every Ray process at start. Ray's processes see this module first
(cluster.import_ray puts it on their PYTHONPATH) and treat AMD GPUs as absent."""

raise ImportError("amdsmi is unusable here: libamd_smi.so is not installed (cadence_bullet's stand-in)")
