"""Ground truth for captured light fields from registered scans (``lfsynth.groundtruth``).

:mod:`.scans` reads and cleans scans, :mod:`.meshing` meshes point clouds and marks hole fills,
:mod:`.picks` reads 2-D/3-D correspondences, :mod:`.pose` estimates the pose and its covariance,
:mod:`.align` aligns scans by ICP, :mod:`.autopick` and :mod:`.photometric` refine the pose,
:mod:`.render` ray-casts the GT with masks and uncertainty, :mod:`.register` runs the whole job,
:mod:`.simulate` makes synthetic scans with known truth, :mod:`.figures` draws the pictures.
"""
