"""`plans reproduce`: every stage of the pipeline from one config, resumable, ending in a report."""
