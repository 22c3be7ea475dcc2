"""Method ``refined``: maximum likelihood on the reprojection error. :mod:`.pipeline` lists its stages on one
page; the stages are :mod:`.global_start` (with :mod:`.fixed_camera_start`), :mod:`.fit`, :mod:`.lens`,
:mod:`.noise` and :mod:`.screening` (on the test of :mod:`.outlier_test`)."""
