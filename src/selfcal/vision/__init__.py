"""Vision: images to sessions with OpenCV. Detectors, correspondence, tracking, overlays and extract."""
