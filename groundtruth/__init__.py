"""Ground truth for captured light fields from registered scans (``lfsynth.groundtruth``).

:mod:`.scans` reads and cleans scans (:mod:`.scan_model` the scan and its checks,
:mod:`.open3d_scans` Open3D's formats, :mod:`.scan_formats` scanner exports: :mod:`.e57_scans`,
:mod:`.ptx_scans`, :mod:`.pts_scans`), :mod:`.scanheaders` checks what a scan file declares
before it is read (one module per format), :mod:`.meshing` meshes point clouds and marks hole
fills, :mod:`.picks` reads 2-D/3-D correspondences, :mod:`.pose` estimates the pose and its
covariance, :mod:`.align` aligns scans by ICP, :mod:`.stations` and :mod:`.station_alignment`
place further stations, :mod:`.autopick` and :mod:`.photometric` refine the pose,
:mod:`.scan_truth` ray-casts the GT with masks and uncertainty, :mod:`.scan_surfaces` builds the
surfaces it casts from, :mod:`.register` runs the whole job (its settings in
:mod:`.register_settings`), :mod:`.figures` draws the pictures. Synthetic scans with known truth
are made by :mod:`lfsynth.simulation.scanner`.
"""
