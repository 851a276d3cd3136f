"""Run results into tables and figures: ``report`` (the navigation figures, the baselines on the
same paths, report.md). Reads run folders; imports ``nav`` to replay the baselines, never the other
way round."""
