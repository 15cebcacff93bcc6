"""What a run leaves behind: tracking metrics, result files (written atomically) and the run figure."""
