"""Person detectors: each turns an image (or a scan) into boxes and scores."""
