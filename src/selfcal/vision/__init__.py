"""Feature detection in images with OpenCV (kept out of the core maths)."""
