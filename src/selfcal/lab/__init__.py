"""The lab: simulation evidence. Monte-Carlo trials against the Cramér-Rao bound, OpenCV's board pipeline
as the baseline, the experiment series, their tables and figures (matplotlib, OpenCV)."""
